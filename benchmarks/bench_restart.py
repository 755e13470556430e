"""Restart: kill -9 the live service mid-run and start it again, as systemd's
Restart= would; how soon does it publish again?

    python benchmarks/bench_restart.py [--kills 3] [--log LOG]

A fake autopilot (companion.service.fake_autopilot) streams the real log over
loopback UDP at 1x; a pymavlink client listens on the service's port. For the
cold start and after every ``kill -9`` + immediate restart it measures, from the
new process's start: first HEARTBEAT and first ATTITUDE from component 191
(target: ATTITUDE within 2 s), and whether the first health mask after the restart
is clean (health starts from fresh data, nothing failed carried over); also the
service process's CPU time (user + system, all threads) when its first ATTITUDE is
received (``cpu_to_attitude_s``: on a loaded machine the wall figure is mostly waiting
for a core, this one is what the start-up costs). A baseline
measured in the same run: the bare interpreter start-up of ``python -c 'import
companion.service.runtime'`` (what no service can beat without a warm spare).
Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.real_data import alfa_tlog  # noqa: E402
from companion.testing.processes import (Client, env, free_ports, start_fake_autopilot,  # noqa: E402
                                         start_service, stop, write_config)

DEFAULT_LOG = alfa_tlog()
OUR_COMP = 191


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of a process so far (/proc, Linux)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def wait_outputs(client: Client, started: float, pid: int, timeout_s: float = 20.0) -> dict:
    """Seconds from ``started`` to our first HEARTBEAT and ATTITUDE; the service's CPU
    seconds then; first failed mask."""
    out = {"heartbeat_s": None, "attitude_s": None, "cpu_to_attitude_s": None,
           "first_failed_mask": None}
    deadline = time.monotonic() + timeout_s
    next_hello = 0.0
    while time.monotonic() < deadline:
        now = time.monotonic()
        if now >= next_hello:
            client.hello()
            next_hello = now + 0.1
        msg = client.conn.recv_match(blocking=True, timeout=0.05)
        if msg is None or msg.get_srcComponent() != OUR_COMP:
            continue
        t = time.monotonic() - started
        mtype = msg.get_type()
        if mtype == "HEARTBEAT" and out["heartbeat_s"] is None:
            out["heartbeat_s"] = round(t, 3)
        elif mtype == "ATTITUDE" and out["attitude_s"] is None:
            out["attitude_s"] = round(t, 3)
            out["cpu_to_attitude_s"] = round(cpu_seconds(pid), 3)
        elif mtype == "NAMED_VALUE_INT" and msg.name == "hlth_fail" and out["first_failed_mask"] is None:
            out["first_failed_mask"] = msg.value
        if out["attitude_s"] is not None and out["first_failed_mask"] is not None:
            break
    return out


def drain(client: Client, seconds: float) -> int:
    n, deadline = 0, time.monotonic() + seconds
    while time.monotonic() < deadline:
        if client.conn.recv_match(blocking=True, timeout=0.05) is not None:
            n += 1
    return n


def interpreter_start(extra_env: dict) -> tuple:
    """(wall, CPU) seconds of a bare interpreter importing the service's modules."""
    start, cpu0 = time.monotonic(), _children_cpu()
    subprocess.run([sys.executable, "-c", "import companion.service.runtime, companion.pipeline, zenoh"],
                   cwd=ROOT, env={**env(), **extra_env}, check=True)
    return time.monotonic() - start, _children_cpu() - cpu0


def _children_cpu() -> float:
    import resource

    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def series(args, kills: int, extra_env: dict) -> dict:
    """Cold start + ``kills`` kill -9/restart cycles with one environment."""
    mav_port, zenoh_port = free_ports()
    config = write_config(args.workdir, zenoh_port)
    interpreter_start(extra_env)  # warm the page cache (and the .pyc cache when enabled)
    baseline, baseline_cpu = min(interpreter_start(extra_env) for _ in range(2))
    client = Client(mav_port)
    autopilot = start_fake_autopilot(args.log, mav_port, args.workdir / "autopilot.json",
                                     "--start", "5", "--speed", "1")
    runs = []
    service = None
    try:
        started = time.monotonic()
        service = start_service(args.workdir, mav_port, config, extra_env=extra_env)
        runs.append({"start": "cold", **wait_outputs(client, started, service.pid)})
        for i in range(kills):
            drain(client, 2.0)  # run a while: a live service with state
            os.kill(service.pid, signal.SIGKILL)
            service.wait(timeout=10)
            drain(client, 0.2)  # whatever the dead one had in flight
            started = time.monotonic()
            service = start_service(args.workdir, mav_port, config, extra_env=extra_env)
            runs.append({"start": f"after kill -9 #{i + 1}",
                         **wait_outputs(client, started, service.pid)})
    finally:
        if service is not None:
            stop(service)
        autopilot.terminate()
        try:
            autopilot.wait(timeout=10)
        except subprocess.TimeoutExpired:
            autopilot.kill()
        client.close()
    restarts = [r["attitude_s"] for r in runs[1:] if r["attitude_s"] is not None]
    cpus = [r["cpu_to_attitude_s"] for r in runs[1:] if r["cpu_to_attitude_s"] is not None]
    return {
        "interpreter_and_imports_s": round(baseline, 3),
        "interpreter_and_imports_cpu_s": round(baseline_cpu, 3),
        "runs": runs,
        "restarts": len(runs) - 1,
        "restarts_publishing": len(restarts),
        "time_to_attitude_after_kill_s_median": round(statistics.median(restarts), 3) if restarts else None,
        "time_to_attitude_after_kill_s_max": max(restarts) if restarts else None,
        "within_2_s": bool(restarts) and len(restarts) == len(runs) - 1 and max(restarts) <= 2.0,
        "cpu_to_attitude_after_kill_s_median": round(statistics.median(cpus), 3) if cpus else None,
        "health_clean_after_restart": all(r["first_failed_mask"] == 0 for r in runs[1:]),
        "attitude_minus_imports_s": round(statistics.median(restarts) - baseline, 3) if restarts else None,
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--kills", type=int, default=3)
    p.add_argument("--log", type=Path, default=DEFAULT_LOG)
    p.add_argument("--workdir", type=Path, default=Path("/tmp/companion_bench_restart"))
    args = p.parse_args()
    args.workdir.mkdir(parents=True, exist_ok=True)
    result = {"benchmark": "restart", "log": args.log.name,
              # as this sandbox runs Python (PYTHONDONTWRITEBYTECODE=1: every module,
              # the 2 MB generated dialect included, is compiled at every start)
              "no_bytecode_cache": series(args, args.kills, {"PYTHONDONTWRITEBYTECODE": "1"}),
              # as an installed package runs (pip compiles .pyc files at install)
              "with_bytecode_cache": series(args, args.kills, {
                  "PYTHONDONTWRITEBYTECODE": "", "PYTHONPYCACHEPREFIX": str(args.workdir / "pycache")})}
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
