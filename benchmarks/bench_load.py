"""Load: the live service under 1x and 5x the recorded message rate over loopback UDP.

    python benchmarks/bench_load.py [--seconds 20] [--speeds 1 5] [--log LOG]

For each speed a fresh ``companion run`` process gets the real ArduPlane log from
the fake autopilot (``--speed X``: X times the messages per second the autopilot
sent). A pymavlink client on the service's port timestamps every ATTITUDE from
component 191. Figures per speed, over the steady part of the run:

* ``attitude_hz`` and ``max_output_gap_s``: outputs keep coming (a stall shows as a
  long gap);
* ``autopilot_s_per_wall_s``: how fast the published ``time_boot_ms`` advances; it
  equals the speed while the service keeps up, and falls short when input queues;
* ``lag_growth_s``: how far the published autopilot time fell behind the input
  over the run (the backlog, in autopilot seconds; ~0 = keeping up);
* ``input_msgs_per_s``: frames the fake autopilot reports it sent, over the wall
  time from its start to its end (process start-up included, so slightly low);
  ``log_msgs_per_s``: the given log's own message rate times the speed;
* service CPU share, and the service's own counters from its Zenoh status
  queryable at the end (``inbox_dropped_oldest``: old frames dropped because the inbox
  was full; ``inbox_depth``/``inbox_depth_max``: the backlog in frames).

Prints JSON, with the 5x/1x ratios measured in the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.real_data import alfa_tlog  # noqa: E402
from companion.testing.processes import (Client, free_ports, start_fake_autopilot,  # noqa: E402
                                         start_service, stop, wait_tcp, write_config)

OUR_COMP = 191


def log_message_rate(path: Path) -> float:
    """Messages per second of log time in ``path`` (what the fake autopilot sends at 1x)."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path), robust_parsing=True)
    n, first, last = 0, None, None
    while (msg := conn.recv_msg()) is not None:
        stamp = getattr(msg, "_timestamp", None)
        if msg.get_type() == "BAD_DATA" or stamp is None:
            continue
        n += 1
        first = stamp if first is None else first
        last = stamp
    return n / (last - first) if n > 1 and last > first else float("nan")


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def zenoh_status(zenoh_port: int):
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{zenoh_port}"]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    with zenoh.open(conf) as session:
        for reply in session.get("companion/*/status", timeout=5.0):
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_string())
    return None


def measure(args, speed: float) -> dict:
    work = args.workdir / f"speed_{speed:g}"
    work.mkdir(parents=True, exist_ok=True)
    mav_port, zenoh_port = free_ports()
    config = write_config(work, zenoh_port)
    service = start_service(work, mav_port, config)
    client = autopilot = None
    try:
        assert wait_tcp(zenoh_port, 60.0), (work / "service.stderr").read_text()[-2000:]
        client = Client(mav_port)
        for _ in range(5):
            client.hello()
            time.sleep(0.05)
        autopilot_started = time.monotonic()
        autopilot = start_fake_autopilot(args.log, mav_port, work / "autopilot.json", "--start", "5",
                                         "--duration", str(args.seconds * speed + 5), "--speed", str(speed))
        cpu0, wall0 = cpu_seconds(service.pid), time.monotonic()
        att = []  # (wall, time_boot_s)
        deadline = wall0 + args.seconds
        next_hello = 0.0
        while time.monotonic() < deadline:
            now = time.monotonic()
            if now >= next_hello:
                client.hello()
                next_hello = now + 0.5
            msg = client.conn.recv_match(blocking=True, timeout=0.05)
            if msg is not None and msg.get_type() == "ATTITUDE" and msg.get_srcComponent() == OUR_COMP:
                att.append((time.monotonic(), msg.time_boot_ms * 1e-3))
        cpu = cpu_seconds(service.pid) - cpu0
        wall = time.monotonic() - wall0
        status = zenoh_status(zenoh_port)
    finally:
        if autopilot is not None:
            autopilot.terminate()
            autopilot.wait(timeout=10)
            autopilot_s = time.monotonic() - autopilot_started
        code = stop(service)
        if client is not None:
            client.close()
    steady = [a for a in att if a[0] >= att[0][0] + 2.0] if att else []
    report = work / "autopilot.json"
    sent = json.loads(report.read_text()).get("sent") if report.exists() else None
    out = {"speed": speed,
           "input_msgs_per_s": round(sent / autopilot_s) if sent and autopilot is not None else None,
           "log_msgs_per_s": round(args.log_rate * speed), "wall_s": round(wall, 1),
           "attitude_messages": len(att), "service_exit_code": code,
           "service_cpu_share": round(cpu / wall, 3)}
    if len(steady) >= 3:
        span = steady[-1][0] - steady[0][0]
        gaps = [b[0] - a[0] for a, b in zip(steady, steady[1:])]
        advance = steady[-1][1] - steady[0][1]
        out.update({
            "attitude_hz": round((len(steady) - 1) / span, 1),
            "max_output_gap_s": round(max(gaps), 3),
            "p99_output_gap_s": round(sorted(gaps)[int(0.99 * (len(gaps) - 1))], 3),
            "autopilot_s_per_wall_s": round(advance / span, 2),
            "keeps_up_ratio": round(advance / span / speed, 3),
            "lag_growth_s": round(speed * span - advance, 2),
        })
    if status is not None:
        counters = status.get("counters", {})
        out["service_counters"] = counters.get("service", {})
        out["timebase_counters"] = counters.get("pipeline", {}).get("timebase", {})
        out["decode_messages"] = counters.get("decode", {}).get("messages")
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=20.0, help="measured wall time per speed")
    p.add_argument("--speeds", type=float, nargs="+", default=[1.0, 5.0])
    p.add_argument("--log", type=Path, default=alfa_tlog())
    p.add_argument("--workdir", type=Path, default=Path("/tmp/companion_bench_load"))
    args = p.parse_args()
    args.log_rate = log_message_rate(args.log)
    runs = [measure(args, s) for s in args.speeds]
    result = {"benchmark": "load", "log": args.log.name, "runs": runs}
    base = runs[0]
    for r in runs[1:]:
        if "attitude_hz" in r and "attitude_hz" in base:
            result[f"attitude_hz_ratio_{r['speed']:g}x_vs_{base['speed']:g}x"] = round(
                r["attitude_hz"] / base["attitude_hz"], 2)
            result[f"cpu_ratio_{r['speed']:g}x_vs_{base['speed']:g}x"] = round(
                r["service_cpu_share"] / max(base["service_cpu_share"], 1e-6), 2)
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
