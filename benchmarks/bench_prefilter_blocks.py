"""Cost of the pre-filter component per IMU sample: per-sample path vs blocks (issue 15).

    python benchmarks/bench_prefilter_blocks.py [--seconds 60] [--repeat 3]

Feeds a jittered IMU stream with a 7 Hz vibration (adaptive banks active) through
``PrefilterComponent.observe`` at 50 and 200 Hz, for several ``block_s`` values, and
prints JSON: µs per sample (best of ``--repeat``, the configurations interleaved so
a busy neighbour hits them alike), the ratio to the per-sample path measured in the
same run, and the latency each block size adds to the published delays. The
one-off bank design is excluded (designs are cached before timing). ``compiled``:
the per-sample path through the numba kernels (``[prefilter] compiled``, loaded
before timing; the time that took is printed as ``kernel_load_s``), else numpy.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.core import SensorCache  # noqa: E402
from companion.prefilter import PrefilterConfig  # noqa: E402
from companion.prefilter.component import PrefilterComponent  # noqa: E402
from companion.samples import ImuSample  # noqa: E402

BLOCKS_S = (0.0, 0.02, 0.05, 0.1, 0.25, 0.5)
#: (block_s, compiled): numpy per sample (the reference), compiled per sample, blocks
CONFIGS = ((0.0, False), (0.0, True)) + tuple((b, False) for b in BLOCKS_S[1:])


def stream(fs: float, seconds: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    n = int(fs * seconds)
    times = 10.0 + np.arange(n) / fs + rng.uniform(-0.1, 0.1, n) / fs
    out = []
    for t in times:
        ax = 0.3 * math.sin(0.5 * t) + 0.8 * math.sin(2 * math.pi * 7.0 * t) + 0.05 * rng.standard_normal()
        out.append(ImuSample(float(t), float(t), (ax, 0.05 * rng.standard_normal(), -9.81),
                             (0.01 * math.sin(t), 0.0, 0.02)))
    return out


def run(samples, block_s: float, compiled: bool = False) -> float:
    pre, cache = PrefilterComponent(PrefilterConfig(block_s=block_s, compiled=compiled)), SensorCache()
    start = time.perf_counter()
    for s in samples:
        pre.observe(s, cache)
        cache.imu = s
    return (time.perf_counter() - start) / len(samples)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    from companion.prefilter import compiled

    t0 = time.perf_counter()
    compiled.load()  # import numba + load the cached machine code (or compile it)
    load_s = time.perf_counter() - t0
    results = []
    for fs in (50.0, 200.0):
        samples = stream(fs, args.seconds)
        run(samples[: int(5 * fs)], 0.0)  # design the banks once (cached)
        best = {c: math.inf for c in CONFIGS}
        for _ in range(args.repeat):
            for c in CONFIGS:
                best[c] = min(best[c], run(samples, *c))
        for b, comp in CONFIGS:
            n = max(1, int(math.floor(b * fs + 1e-9)))
            results.append({"imu_hz": fs, "block_s": b, "compiled": comp, "block_samples": n,
                            "added_latency_s": round((n - 1) / fs, 4),
                            "us_per_sample": round(best[(b, comp)] * 1e6, 1),
                            "ratio_to_per_sample": round(best[(b, comp)] / best[(0.0, False)], 3)})
    print(json.dumps({"benchmark": "prefilter_blocks", "seconds": args.seconds,
                      "kernel_load_s": round(load_s, 2), "results": results}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
