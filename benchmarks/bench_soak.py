"""Soak: >= 8 flight hours through ONE SampleChain in one process, at full speed.

    python benchmarks/bench_soak.py [--hours 8] [--log LOG] [--tracemalloc]

The real ArduPlane log (132 s) is decoded once and played in a loop with both
clocks (autopilot time and receive time) shifted by the loop period each time,
so the time base sees one continuous flight of ``--hours`` hours. The outputs go
through the replay writer (CSV rows, reference interpolation, scoring) into a
temporary folder, as in ``companion replay``.

Prints JSON with, at every flight hour: peak and current RSS, the sizes of every
container inside the chain and the writer (time base heap and tables, reference
queue, pending rows, each component's buffers), and a list of containers that
grew between the first and the last hour. Output checks, in the same run:

* ``prefix_identical``: the first loops of the long run equal a fresh short run
  over the same data, value for value (nothing depends on wall time or history
  that a shorter run would not have).
* ``steady_state_max_diff``: the loop played at ~1 h against the loop at the end,
  per channel (max |difference|, SI units); 0 means the same data gives the same
  outputs after 8 h as after 1 h (no drift, no accumulating state).
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import json
import logging
import math
import resource
import sys
import tempfile
import time
import tracemalloc
from collections import deque
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.outputs import ReplayWriter  # noqa: E402
from companion.chain import SampleChain  # noqa: E402
from mavlink_bridge.decode import Decoder  # noqa: E402
from mavlink_bridge.logs import open_log  # noqa: E402

from benchmarks.real_data import alfa_tlog  # noqa: E402

DEFAULT_LOG = alfa_tlog()


def decode_once(path: Path):
    decoder = Decoder()
    source = open_log(path)
    samples = [s for msg, t in source for s in decoder.decode(msg, t)]
    source.close()
    return samples


def loop_period(samples) -> float:
    timed = [s.time_s for s in samples if math.isfinite(s.time_s)]
    logs = [s.log_time_s for s in samples if math.isfinite(s.log_time_s)]
    span = max(max(timed) - min(timed), max(logs) - min(logs))
    return span + 0.1  # one IMU interval after the last sample: the next loop follows on


def shifted(sample, shift: float):
    t = sample.time_s + shift if math.isfinite(sample.time_s) else sample.time_s
    return dataclasses.replace(sample, time_s=t, log_time_s=sample.log_time_s + shift)


def rss_mb() -> dict:
    current = None
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                current = int(line.split()[1]) / 1024.0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {"rss_mb": round(current, 1), "peak_rss_mb": round(peak, 1)}


def container_sizes(root, name: str, depth: int = 7) -> dict:
    """len() of every list/dict/deque/set/ndarray reachable through attributes."""
    import numpy as np

    sizes, seen = {}, set()

    def walk(obj, path, level):
        if id(obj) in seen or level > depth:
            return
        seen.add(id(obj))
        if isinstance(obj, (list, tuple, deque, set, frozenset, dict)):
            if isinstance(obj, (list, deque, set, dict)):
                sizes[path] = len(obj)
            items = obj.items() if isinstance(obj, dict) else enumerate(obj)
            for i, (k, v) in enumerate(items):
                if i >= 8:  # the first few elements are enough to find nested buffers
                    break
                walk(v, f"{path}[{k!r}]" if isinstance(obj, dict) else f"{path}[{k}]", level + 1)
            return
        if isinstance(obj, np.ndarray):
            sizes[path] = int(obj.size)
            return
        if isinstance(obj, (str, bytes, int, float, bool, type(None))) or callable(obj) and not hasattr(obj, "__dict__"):
            return
        attrs = {}
        if hasattr(obj, "__dict__"):
            attrs.update(vars(obj))
        for slot in getattr(type(obj), "__slots__", ()):
            if hasattr(obj, slot):
                attrs[slot] = getattr(obj, slot)
        if type(obj).__module__.split(".")[0] not in ("companion", "mavlink_bridge", "filterpy",
                                                       "collections", "builtins", "__main__"):
            return
        for key, value in attrs.items():
            walk(value, f"{path}.{key}", level + 1)

    walk(root, name, 0)
    return sizes


def growing(first: dict, last: dict, slack: int = 16) -> dict:
    return {k: [first[k], v] for k, v in sorted(last.items())
            if k in first and v > first[k] + slack and v > 1.2 * first[k]}


def snapshot_rows(snaps):
    return [(round(s.time_s, 9), tuple(sorted(s.values.items()))) for s in snaps]


def run(samples, loops: int, period: float, out_dir: Path, checkpoints=(), on_checkpoint=None,
        keep_loops=()):
    """Play ``loops`` loops through one chain; keep the snapshots of ``keep_loops``."""
    box = {}
    chain = SampleChain(on_reference=lambda s: box["w"].add_reference(s))
    writer = ReplayWriter(out_dir, chain.core.registry, chain.core.label_names)
    box["w"] = writer
    kept = {k: [] for k in keep_loops}
    for k in range(loops):
        shift = k * period
        for sample in samples:
            for snap in chain.push(shifted(sample, shift)):
                writer.add_snapshot(snap)
                if k in kept:
                    kept[k].append(snap)
        if on_checkpoint is not None and (k + 1) in checkpoints:
            on_checkpoint(k + 1, chain, writer)
    for snap in chain.flush():
        writer.add_snapshot(snap)
    writer.close()
    return chain, writer, kept


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--hours", type=float, default=8.0, help="flight hours to play")
    p.add_argument("--log", type=Path, default=DEFAULT_LOG)
    p.add_argument("--tracemalloc", action="store_true",
                   help="also report Python heap growth (tracemalloc; ~2x slower)")
    args = p.parse_args()
    logging.disable(logging.WARNING)

    samples = decode_once(args.log)
    period = loop_period(samples)
    loops = math.ceil(args.hours * 3600.0 / period)
    hour_marks = {max(1, round(h * 3600.0 / period)): h for h in range(1, math.ceil(args.hours) + 1)}
    hour_marks[loops] = round(loops * period / 3600.0, 2)
    # the loop played at the end of the first hour (or the second loop of a short run)
    ref_loop = min(max(1, round(3600.0 / period)) - 1, max(loops - 2, 0))
    if args.tracemalloc:
        tracemalloc.start()

    checkpoints, first_sizes = [], {}
    wall0 = time.perf_counter()

    def on_checkpoint(k, chain, writer):
        gc.collect()
        sizes = container_sizes(chain, "chain")
        sizes.update(container_sizes(writer, "writer"))
        point = {"flight_hours": hour_marks[k], "loops": k, "wall_s": round(time.perf_counter() - wall0, 1),
                 **rss_mb(), "timebase_heap": len(chain.aligner._heap),
                 "reference_queue": len(writer.reference._samples), "pending_rows": len(writer._pending),
                 "rows_written": writer.rows, "component_errors": dict(chain.core.errors)}
        if args.tracemalloc:
            current, peak = tracemalloc.get_traced_memory()
            point["python_heap_mb"] = round(current / 2**20, 2)
        if not first_sizes:
            first_sizes.update(sizes)
        point["largest_containers"] = dict(sorted(sizes.items(), key=lambda kv: -kv[1])[:8])
        point["grew_since_first_hour"] = growing(first_sizes, sizes)
        checkpoints.append(point)
        print(json.dumps({k: point[k] for k in ("flight_hours", "wall_s", "rss_mb", "peak_rss_mb")}),
              file=sys.stderr, flush=True)

    with tempfile.TemporaryDirectory() as tmp:
        chain, writer, kept = run(samples, loops, period, Path(tmp) / "long", set(hour_marks),
                                  on_checkpoint, keep_loops=(0, 1, ref_loop, loops - 1))
        wall = time.perf_counter() - wall0
        _, _, short = run(samples, 2, period, Path(tmp) / "short", keep_loops=(0, 1))
    prefix_identical = (snapshot_rows(kept[0]) == snapshot_rows(short[0])
                        and snapshot_rows(kept[1]) == snapshot_rows(short[1]))

    # Same data, played at ~1 h and at the end: compare channel by channel.
    early, late = kept[ref_loop], kept[loops - 1]
    diffs, unmatched = {}, 0
    for a, b in zip(early, late):
        if abs((b.time_s - a.time_s) - (loops - 1 - ref_loop) * period) > 1e-6:
            unmatched += 1
            continue
        for name, va in a.values.items():
            vb = b.values.get(name)
            if (va is None) != (vb is None):
                diffs[name] = max(diffs.get(name, 0.0), math.inf)
            elif va is not None:
                d = abs(va - vb)
                if "yaw" in name or "heading" in name or "track" in name:
                    d = abs(math.remainder(va - vb, 2 * math.pi))
                diffs[name] = max(diffs.get(name, 0.0), d)
    differing = sorted(((k, v) for k, v in diffs.items() if v > 0), key=lambda kv: -kv[1])
    worst = dict(differing[:12])
    virtual = {k: diffs.get(k) for k in ("roll", "pitch", "heading", "track", "groundspeed")}

    result = {
        "benchmark": "soak",
        "log": args.log.name,
        "loop_period_s": round(period, 3),
        "loops": loops,
        "flight_hours": round(loops * period / 3600.0, 2),
        "samples_per_loop": len(samples),
        "wall_time_s": round(wall, 1),
        "realtime_factor": round(loops * period / wall, 1),
        "rows_written": writer.rows,
        "peak_rss_mb_at_1h": checkpoints[0]["peak_rss_mb"],
        "peak_rss_mb_at_end": checkpoints[-1]["peak_rss_mb"],
        "rss_growth_mb_1h_to_end": round(checkpoints[-1]["rss_mb"] - checkpoints[0]["rss_mb"], 1),
        "containers_grown_1h_to_end": checkpoints[-1]["grew_since_first_hour"],
        "prefix_identical_to_short_run": prefix_identical,
        "steady_state_epochs_compared": min(len(early), len(late)) - unmatched,
        "steady_state_epochs_misaligned": unmatched,
        "steady_state_channels_compared": len(diffs),
        "steady_state_channels_differing": len(differing),
        "steady_state_differing_channels": [k for k, _ in differing],
        "steady_state_virtual_outputs_max_diff_si": virtual,
        "steady_state_max_diff_si": {k: (None if math.isinf(v) else float(f"{v:.3g}")) for k, v in worst.items()},
        "timebase_counters": chain.aligner.to_dict(),
        "component_errors": dict(chain.core.errors),
        "checkpoints": checkpoints,
    }
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
