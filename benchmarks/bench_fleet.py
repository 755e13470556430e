"""Batch throughput on a Dask cluster against the local process pool, same run.

    python benchmarks/bench_fleet.py [--logs 20] [--duration 30] [--workers 2]

Simulates ``--logs`` short JSBSim flights (pattern, 10 Hz ArduPlane telemetry; a
few distinct seeds, copied to reach the count), then replays the batch twice into
fresh folders: ``run_batch(jobs=N)`` (the local ``--jobs N`` pool) and
``run_batch(scheduler=...)`` on a ``distributed.LocalCluster`` of N single-thread
worker processes on loopback (the ``--scheduler`` path: bytes to the workers, files
back). Prints JSON: logs/s of each, their ratio (Dask / local), and the cluster's
start-up time, which the Dask figure excludes (a real cluster is already running).
No reports (``--report`` costs the same on both paths). Wall-clock figures: on a
shared machine they move with the neighbours' load.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def make_logs(folder: Path, n: int, duration_s: float, distinct: int) -> list:
    from companion.sim import simulate

    for seed in range(1, distinct + 1):
        simulate("pattern", duration_s=duration_s, seed=seed, out_path=folder / f"seed{seed}.tlog")
    logs = []
    for i in range(n):
        src = folder / f"seed{1 + i % distinct}.tlog"
        dst = folder / "batch" / f"flight{i:02d}.tlog"
        dst.parent.mkdir(exist_ok=True)
        shutil.copy(src, dst)
        shutil.copy(src.with_suffix(".truth.csv"), dst.with_suffix(".truth.csv"))
        logs.append(dst)
    return logs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--logs", type=int, default=20)
    ap.add_argument("--duration", type=float, default=30.0, help="seconds of flight per log")
    ap.add_argument("--distinct", type=int, default=4, help="distinct simulated flights")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()

    from distributed import LocalCluster

    from companion.batch import run_batch

    with tempfile.TemporaryDirectory(prefix="bench-fleet-") as tmp:
        tmp = Path(tmp)
        logs = make_logs(tmp, args.logs, args.duration, args.distinct)
        folder = logs[0].parent
        t0 = time.perf_counter()
        run_batch([folder], tmp / "local", report=False, jobs=args.workers)
        local_s = time.perf_counter() - t0

        t0 = time.perf_counter()
        with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster:
            startup_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            run_batch([folder], tmp / "dask", report=False, scheduler=cluster.scheduler_address)
            dask_s = time.perf_counter() - t0
        rows = json.loads((tmp / "dask" / "index.json").read_text())
        same = json.loads((tmp / "local" / "index.json").read_text()) == rows
    print(json.dumps({
        "logs": args.logs, "flight_s_per_log": args.duration, "workers": args.workers,
        "local_jobs_wall_s": round(local_s, 2), "local_logs_per_s": round(args.logs / local_s, 3),
        "dask_wall_s": round(dask_s, 2), "dask_logs_per_s": round(args.logs / dask_s, 3),
        "ratio_dask_over_local": round(local_s / dask_s, 3),
        "dask_cluster_startup_s": round(startup_s, 2),
        "indexes_identical": same, "ok_logs": sum(r["status"] == "ok" for r in rows),
    }, indent=2))


if __name__ == "__main__":
    main()
