"""Wall time of `companion simulate` for a 10-minute flight (target: well under a minute).

Measures, in the same run, a baseline of bare JSBSim stepping (same aircraft, same
integration rate and length, no autopilot, sensors or MAVLink), so the figures can
be compared across machines as a ratio. Prints one JSON object.

    python3 benchmarks/bench_simulate.py [--duration 600] [--scenario pattern px4_highrate]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from companion.sim import load_scenario, simulate  # noqa: E402
from companion.sim.flight import make_fdm  # noqa: E402


def bare_jsbsim_s(scenario, duration_s: float) -> float:
    sc = load_scenario(scenario)
    fdm, _wind = make_fdm(sc, 0)
    n = int(round(duration_s * sc.sim.integration_hz))
    t0 = time.perf_counter()
    for _ in range(n):
        fdm.run()
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--scenario", nargs="+", default=["pattern", "px4_highrate"])
    args = ap.parse_args()
    results = {"duration_s": args.duration, "load_average_1min": round(os.getloadavg()[0], 2),
               "scenarios": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.scenario:
            base = bare_jsbsim_s(name, args.duration)
            t0, c0 = time.perf_counter(), time.process_time()
            res = simulate(name, duration_s=args.duration, seed=0, out_path=Path(tmp) / f"{name}.tlog")
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            sc = res.scenario
            results["scenarios"][name] = {
                "profile": sc.telemetry.profile,
                "imu_hz": sc.telemetry.imu_hz,
                "integration_hz": sc.sim.integration_hz,
                "wall_s": round(wall, 2),
                "cpu_s": round(cpu, 2),  # less sensitive to other jobs on a shared machine
                "realtime_factor": round(args.duration / wall, 1),
                "bare_jsbsim_s": round(base, 2),
                "ratio_vs_bare_jsbsim": round(wall / base, 2),
                "messages": sum(res.message_counts.values()),
                "tlog_mb": round(res.tlog_path.stat().st_size / 1e6, 2),
                "truth_rows": sum(1 for _ in open(res.truth_path)) - 1,
            }
    print(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
