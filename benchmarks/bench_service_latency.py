"""Input-to-output latency and CPU of ``companion run`` at a 200 Hz (or ``--imu-hz``) IMU stream.

    python3 benchmarks/bench_service_latency.py [--seconds 20] [--imu-hz 200,50] [--windows 0,0.03]

A synthetic ArduPilot (HEARTBEAT 1 Hz, RAW_IMU at the IMU rate, ATTITUDE 50 Hz, GPS_RAW_INT
5 Hz stamped ``GPS_LATE_S`` before it is sent — the fix time, as the real link's
GPS_RAW_INT, ``bench_link_lateness.py`` — VFR_HUD and SCALED_PRESSURE 10 Hz; level
flight at 15 m/s with sensor noise) streams over loopback UDP to the service running
as its own process. ``--windows``: the service's ``[service] reorder_window_s``
values to measure (0 = release on arrival, the default since issue 15). Latency is
from sending the RAW_IMU sample whose time an output epoch carries to receiving
our ATTITUDE with that ``time_boot_ms`` (``latency_*``: when this loop read it, up to
2 ms late as it sleeps between polls; ``latency_kernel_*``: the kernel's arrival stamp
of that datagram, ``SO_TIMESTAMPNS``, the service's and the link's share alone). CPU is the service process's user+system
time over the streaming period, in % of one core (also split: its main thread — the
pipeline loop — and its other threads: keep-alive, Zenoh, the receiver on links other
than ``udpin``), with ``wakeups_per_s`` (voluntary context switches of all threads).
``--profile DIR``: a cProfile of the service's main loop over the timed period.

Baseline, measured in the same run: a bare pymavlink relay process that answers
every RAW_IMU with an ATTITUDE at once (the cost of the I/O path alone). Prints one
JSON object.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from mavlink_bridge.link import _STAMP_SPACE, _arrival, _enable_arrival_stamps  # noqa: E402

#: GPS_RAW_INT carries its fix time, this much before it is sent (real link: p99 42 ms)
GPS_LATE_S = 0.04
#: autopilot seconds since boot at the start of the stream
BOOT0_S = 1000.0


def _free_port(kind=socket.SOCK_DGRAM):
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cpu_seconds(pid: int) -> float:
    return _cpu_seconds_of(Path(f"/proc/{pid}/stat"))


def _main_thread_cpu_seconds(pid: int) -> float:
    """CPU time of the process's main thread (its task id is the pid)."""
    try:
        return _cpu_seconds_of(Path(f"/proc/{pid}/task/{pid}/stat"))
    except OSError:
        return math.nan


def _wakeups(pid: int) -> int:
    """Voluntary context switches of all the process's threads (each one a wait that ended)."""
    n = 0
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            for line in (task / "status").read_text().splitlines():
                if line.startswith("voluntary_ctxt_switches"):
                    n += int(line.split()[1])
        except OSError:  # a thread that just ended
            pass
    return n


def _cpu_seconds_of(stat: Path) -> float:
    fields = stat.read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _env():
    e = dict(os.environ)
    e["PYTHONPATH"] = str(REPO) + os.pathsep + e.get("PYTHONPATH", "")
    return e


def relay(port: int) -> int:
    """Baseline: receive on udpin, answer each RAW_IMU with ATTITUDE immediately."""
    from mavlink_bridge import dialect

    mavutil = dialect.use()
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=191,
                                      dialect=dialect.NAME)
    while True:
        m = conn.recv_match(blocking=True, timeout=0.5)
        if m is not None and m.get_type() == "RAW_IMU":
            conn.mav.attitude_send(int(m.time_usec // 1000), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def stream(port: int, seconds: float, target_pid: int, imu_hz: float = 200.0, on_timed=None):
    """Send the synthetic autopilot stream; returns (latencies_s, att_rate_hz, cpu_pct).
    ``on_timed()`` is called when the timed period starts (after the warm-up)."""
    from mavlink_bridge import dialect

    m = dialect.mavlink
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    sock.setblocking(False)
    stamps = _enable_arrival_stamps(sock)
    mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
    rx = m.MAVLink(None)
    rng = random.Random(1)
    dest = ("127.0.0.1", port)

    def send(msg):
        sock.sendto(bytes(msg.pack(mav)), dest)

    sent_at = {}
    lat = []
    lat_kernel = []  # from the datagram's arrival as the kernel stamped it
    att_times = []

    def poll():
        now = time.perf_counter()
        to_clock = now - time.time()
        while True:
            try:
                if stamps:
                    data, anc, _flags, _addr = sock.recvmsg(65535, _STAMP_SPACE)
                else:
                    data, anc = sock.recvfrom(65535)[0], ()
            except BlockingIOError:
                return
            t_rx = _arrival(anc, to_clock, now) if stamps else math.nan
            for msg in rx.parse_buffer(data) or []:
                if msg.get_type() == "ATTITUDE" and msg.get_srcComponent() == 191:
                    t_send = sent_at.get(msg.time_boot_ms)
                    if t_send is not None:
                        lat.append(time.perf_counter() - t_send)
                        lat_kernel.append(t_rx - t_send)
                    att_times.append(msg.time_boot_ms)

    boot0 = BOOT0_S
    # heartbeats so the service finds the vehicle
    for _ in range(3):
        send(mav.heartbeat_encode(m.MAV_TYPE_FIXED_WING, m.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4))
        time.sleep(0.3)
        poll()
    wall0 = time.perf_counter()
    # Warm-up, streaming all along: until outputs keep up (the pipeline designs its
    # filters on the first IMU samples, which takes seconds at 200 Hz), at most 60 s.
    timed_from = None
    i = 0
    while True:
        if timed_from is None:
            recent = lat[-50:]
            if (len(recent) == 50 and max(recent) < 0.2) or i >= 60 * imu_hz:
                timed_from = i
                warmup_s = i / imu_hz
                lat.clear()
                lat_kernel.clear()
                att_times.clear()
                if on_timed is not None:
                    on_timed()
                cpu0 = _cpu_seconds(target_pid)
                wake0 = _wakeups(target_pid)
                main0 = _main_thread_cpu_seconds(target_pid)
                wall_t0 = time.perf_counter()
        elif i >= timed_from + seconds * imu_hz:
            break
        t = boot0 + i / imu_hz
        due = wall0 + i / imu_hz
        while True:
            poll()
            d = due - time.perf_counter()
            if d <= 0:
                break
            time.sleep(min(d, 0.002))
        msgs = synthetic_tick(mav, rng, i, imu_hz, boot0)
        sent_at[int(round(t * 1e6)) // 1000] = time.perf_counter()
        for msg in msgs:
            send(msg)
        i += 1
    wall = time.perf_counter() - wall_t0
    cpu = _cpu_seconds(target_pid) - cpu0
    main_cpu = _main_thread_cpu_seconds(target_pid) - main0
    wakeups = (_wakeups(target_pid) - wake0) / wall
    end = time.perf_counter() + 0.5
    while time.perf_counter() < end:
        poll()
        time.sleep(0.005)
    sock.close()
    span = (max(att_times) - min(att_times)) / 1000.0 if len(att_times) > 1 else 0.0
    rate = (len(set(att_times)) - 1) / span if span > 0 else 0.0
    return lat, rate, 100.0 * cpu / wall, warmup_s, 100.0 * main_cpu / wall, wakeups, lat_kernel


def synthetic_tick(mav, rng, i: int, imu_hz: float, boot0: float = None):
    """The synthetic autopilot's frames of IMU tick ``i`` (message objects, in sending
    order): RAW_IMU, then ATTITUDE at 50 Hz, VFR_HUD + SCALED_PRESSURE at 10 Hz,
    GPS_RAW_INT at 5 Hz (stamped GPS_LATE_S early), HEARTBEAT at 1 Hz."""
    from mavlink_bridge import dialect

    m = dialect.mavlink
    boot0 = BOOT0_S if boot0 is None else boot0
    every = {hz: max(1, int(round(imu_hz / hz))) for hz in (50.0, 10.0, 5.0, 1.0)}
    t = boot0 + i / imu_hz
    t_us = int(round(t * 1e6))
    out = [mav.raw_imu_encode(t_us, int(rng.gauss(0, 20)), int(rng.gauss(0, 20)),
                              int(-1000 + rng.gauss(0, 20)), int(rng.gauss(0, 5)),
                              int(rng.gauss(0, 5)), int(rng.gauss(0, 5)),
                              int(200 + rng.gauss(0, 3)), int(rng.gauss(0, 3)), int(400 + rng.gauss(0, 3)))]
    t_ms = t_us // 1000
    if i % every[50.0] == 0:
        out.append(mav.attitude_encode(t_ms, rng.gauss(0, 0.01), rng.gauss(0, 0.01), math.pi / 2,
                                       0.0, 0.0, 0.0))
    if i % every[10.0] == 0:
        out.append(mav.vfr_hud_encode(15.0 + rng.gauss(0, 0.2), 15.0, 90, 50, 100.0 + rng.gauss(0, 0.1),
                                      rng.gauss(0, 0.1)))
        out.append(mav.scaled_pressure_encode(t_ms, 1000.0 + rng.gauss(0, 0.01), 1.4 + rng.gauss(0, 0.02),
                                              int(2000 + rng.gauss(0, 5))))
    if i % every[5.0] == 0 and t - GPS_LATE_S > boot0:
        t_fix = t - GPS_LATE_S
        lon = int((-79.9 + (15.0 * (t_fix - boot0)) / 84_000.0) * 1e7)
        out.append(mav.gps_raw_int_encode(int(round(t_fix * 1e6)), 3, int(40.59e7), lon, 100_000, 80, 120,
                                          1500, 9000, 12))
    if i % every[1.0] == 0:
        out.append(mav.heartbeat_encode(m.MAV_TYPE_FIXED_WING, m.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4))
    return out


def _pct(values, q):
    if not values:
        return None
    v = sorted(values)
    return v[min(len(v) - 1, int(round(q / 100.0 * (len(v) - 1))))]


def _summary(lat, rate, cpu, warmup_s, main_cpu=math.nan, wakeups=math.nan, lat_kernel=()):
    kernel = [x for x in lat_kernel if math.isfinite(x)]
    return {"warmup_s": round(warmup_s, 1), "samples": len(lat), "latency_p50_ms": round(1e3 * _pct(lat, 50), 2) if lat else None,
            "latency_p99_ms": round(1e3 * _pct(lat, 99), 2) if lat else None,
            # the same latency to the kernel's arrival stamp of our ATTITUDE datagram, not
            # to when this loop (which sleeps up to 2 ms between polls) read it
            "latency_kernel_p50_ms": round(1e3 * _pct(kernel, 50), 2) if kernel else None,
            "latency_kernel_p99_ms": round(1e3 * _pct(kernel, 99), 2) if kernel else None,
            "attitude_rate_hz": round(rate, 1), "cpu_percent_of_one_core": round(cpu, 1),
            # the process's main thread (the service's pipeline loop) and the rest
            # (its receiver, keep-alive and Zenoh threads); the relay has one thread
            "cpu_percent_main_thread": round(main_cpu, 1),
            "cpu_percent_other_threads": round(cpu - main_cpu, 1),
            # voluntary context switches per second, all threads: each wake-up of a
            # sleeping thread costs cold caches (issue 15: the live/replay cost gap)
            "wakeups_per_s": round(wakeups)}


def run_service(seconds: float, window: float, imu_hz: float, profile_dir=None) -> dict:
    port, zport = _free_port(), _free_port(socket.SOCK_STREAM)
    env, on_timed = _env(), None
    if profile_dir is not None:
        # cProfile of the service's main loop over the timed period (runtime.py)
        Path(profile_dir).mkdir(parents=True, exist_ok=True)
        env["COMPANION_PROFILE"] = str(Path(profile_dir) / f"service_{imu_hz:g}hz_w{window:g}.pstats")
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "bench.toml"
        cfg.write_text(f"[service]\nreorder_window_s = {window}\nattitude_output = \"always\"\n"
                       f"[zenoh]\nlisten = \"tcp/127.0.0.1:{zport}\"\n")
        proc = subprocess.Popen([sys.executable, "-m", "companion.cli", "--log-level", "WARNING",
                                 "run", "--mavlink", f"udpin:127.0.0.1:{port}", "--config", str(cfg)],
                                cwd=REPO, env=env, stderr=subprocess.DEVNULL)
        if profile_dir is not None:
            on_timed = lambda: proc.send_signal(signal.SIGUSR1)  # noqa: E731
        try:
            _wait_tcp(zport, 30.0)
            res = stream(port, seconds, proc.pid, imu_hz, on_timed)
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=15)
    out = _summary(*res)
    out["reorder_window_s"] = window
    return out


def run_relay(seconds: float, imu_hz: float) -> dict:
    port = _free_port()
    proc = subprocess.Popen([sys.executable, __file__, "--relay", str(port)], cwd=REPO, env=_env())
    try:
        time.sleep(2.0)
        res = stream(port, seconds, proc.pid, imu_hz)
    finally:
        proc.kill()
        proc.wait(timeout=5)
    return _summary(*res)


def _wait_tcp(port, timeout_s):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return
        except OSError:
            time.sleep(0.1)
    raise RuntimeError("service did not start")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--imu-hz", default="200", help="IMU rates to measure, comma-separated (e.g. 200,50)")
    ap.add_argument("--windows", default="0,0.03", help="reorder windows to measure, comma-separated")
    ap.add_argument("--profile", metavar="DIR", default=None,
                    help="write a cProfile of the service's main loop over the timed period to "
                         "DIR/service_<imu>hz_w<window>.pstats (profiling adds its own cost: "
                         "do not read CPU figures from such a run)")
    ap.add_argument("--relay", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.relay is not None:
        return relay(args.relay)
    runs = []
    for imu_hz in (float(x) for x in args.imu_hz.split(",")):
        baseline = run_relay(args.seconds, imu_hz)
        results = {"imu_rate_hz": imu_hz, "seconds": args.seconds, "cores": os.cpu_count(),
                   "load_average_1min": round(os.getloadavg()[0], 2),
                   "baseline_pymavlink_relay": baseline, "service": []}
        for w in (float(x) for x in args.windows.split(",")):
            r = run_service(args.seconds, w, imu_hz, args.profile)
            if r["latency_p50_ms"] and baseline["latency_p50_ms"]:
                r["p50_vs_baseline"] = round(r["latency_p50_ms"] / baseline["latency_p50_ms"], 1)
                r["cpu_vs_baseline"] = round(r["cpu_percent_of_one_core"]
                                             / max(baseline["cpu_percent_of_one_core"], 0.1), 1)
            results["service"].append(r)
        runs.append(results)
    print(json.dumps(runs[0] if len(runs) == 1 else runs, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
