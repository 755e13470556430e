"""Replay throughput of the full pipeline against pymavlink's bare read of the same
file, measured in the same run (issue 2's first figure).

    python benchmarks/bench_replay.py [LOG ...]

Prints JSON: for each log, messages/s of a bare ``recv_msg`` loop, messages/s and
realtime factor of ``replay_log`` (decode, time base, every component, CSV), and
their ratio (issue 2's target >= 0.5: the pipeline costs no more than parsing does;
issue 15's: >= 0.25 on a 50 Hz simulated flight, >= 0.3 on the real 10 Hz log). Each
figure is the best of ``--repeat`` runs, so a busy neighbour process does not
decide it. The same ratio in CPU time of this process (``time.process_time``) is
printed too: on a shared machine it moves much less than the wall-clock one.
``first_run_cpu_s`` is the first replay's CPU: it alone pays the one-off costs a
``companion replay`` process pays (the lazy imports of the tlog reader and its
generated dialect, the pre-filter's bank design), which the best-of figures leave out.

``--overhead`` also replays each log with the EKF, the estimators' frontend and the
health monitor turned into no-ops (``outside_components_cpu_s``: reading, decoding,
time base, dispatch, pre-filter, snapshots, CSV; issue 15) and with the pre-filter a
no-op too (``ingest_dispatch_cpu_s``), best of ``--repeat`` each, as in issue 15's
"with all four components turned into no-ops" figure.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pymavlink import mavutil  # noqa: E402

from companion.replay import replay_log  # noqa: E402

from benchmarks.real_data import alfa_tlog  # noqa: E402

DEFAULT_LOG = alfa_tlog()


def bare_read(path: Path) -> tuple[int, float, float]:
    start, cpu = time.perf_counter(), time.process_time()
    conn = mavutil.mavlink_connection(str(path), robust_parsing=True, dialect="ardupilotmega")
    n = 0
    while conn.recv_msg() is not None:
        n += 1
    return n, time.perf_counter() - start, time.process_time() - cpu


def pipeline(path: Path) -> tuple[dict, float, float]:
    with tempfile.TemporaryDirectory() as tmp:
        start, cpu = time.perf_counter(), time.process_time()
        summary = replay_log(path, Path(tmp))
        return summary, time.perf_counter() - start, time.process_time() - cpu


@contextlib.contextmanager
def components_off(prefilter: bool):
    """The components' per-sample and per-epoch methods as no-ops, restored after."""
    from companion.ekf.component import EkfComponent
    from companion.estimators.frontend import VirtualSensorFrontend
    from companion.estimators.inputs import InputBuilder
    from companion.health.component import HealthMonitor
    from companion.prefilter.component import PrefilterComponent

    # the frontend binds its observe to its InputBuilder's on each instance, so the
    # builder's own method is the one to silence
    classes = (EkfComponent, VirtualSensorFrontend, InputBuilder, HealthMonitor) + \
        ((PrefilterComponent,) if prefilter else ())
    # (an inherited method, e.g. the health monitor's observe, is shadowed, then unshadowed)
    saved = [(cls, name, vars(cls).get(name)) for cls in classes
             for name in ("observe", "epoch", "fast_epoch", "prime") if hasattr(cls, name)]
    for cls, name, _ in saved:
        setattr(cls, name, lambda self, *args, **kwargs: None)
    try:
        yield
    finally:
        for cls, name, method in saved:
            if method is None:
                delattr(cls, name)
            else:
                setattr(cls, name, method)


def overhead(path: Path, repeat: int, bare_cpu: float) -> dict:
    """Best-of-``repeat`` CPU of the replay without the components' work."""
    out = {}
    for key, prefilter in (("outside_components_cpu_s", False), ("ingest_dispatch_cpu_s", True)):
        with components_off(prefilter):
            out[key] = round(min(pipeline(path)[2] for _ in range(repeat)), 3)
        out[key.replace("_cpu_s", "_cpu_ratio_vs_bare_read")] = round(bare_cpu / out[key], 3)
    return out


def measure(path: Path, repeat: int) -> dict:
    bares = [bare_read(path) for _ in range(repeat)]
    fulls = [pipeline(path) for _ in range(repeat)]
    bare = min(bares, key=lambda r: r[1])
    summary, wall, _ = min(fulls, key=lambda r: r[1])
    bare_cpu = min(r[2] for r in bares)
    pipe_cpu = min(r[2] for r in fulls)
    bare_rate = bare[0] / bare[1]
    pipe_rate = summary["messages_read"] / wall
    return {
        "log": path.name,
        "messages": bare[0],
        "bare_pymavlink_msgs_per_s": round(bare_rate),
        "pipeline_msgs_per_s": round(pipe_rate),
        "pipeline_realtime_factor": round(summary["flight_duration_s"] / wall, 1),
        "throughput_ratio_vs_bare_read": round(pipe_rate / bare_rate, 3),
        "bare_read_cpu_s": round(bare_cpu, 3),
        "pipeline_cpu_s": round(pipe_cpu, 3),
        "first_run_cpu_s": round(fulls[0][2], 3),
        "cpu_ratio_vs_bare_read": round(bare_cpu / pipe_cpu * summary["messages_read"] / bare[0], 3),
        "target_ratio": 0.5,  # issue 2's; issue 15 asks for the figures below
        "issue_15_targets": {"simulated_50hz_flight": 0.25, "real_10hz_log": 0.3},
        "epochs": summary["rows"],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("logs", nargs="*", type=Path)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--overhead", action="store_true",
                        help="also replay without the EKF, frontend and health (and pre-filter) work")
    args = parser.parse_args()
    logs = args.logs or [DEFAULT_LOG]
    results = [measure(p, args.repeat) for p in logs]
    if args.overhead:
        for p, r in zip(logs, results):
            r.update(overhead(p, args.repeat, r["bare_read_cpu_s"]))
    print(json.dumps({"benchmark": "replay_throughput", "results": results}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
