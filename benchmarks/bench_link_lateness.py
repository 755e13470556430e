"""How late each stream's samples arrive relative to the IMU, on real and simulated links.

    python3 benchmarks/bench_link_lateness.py [--no-sim] [--sim-seconds 60]

For every timed sample (its own autopilot time stamp) of a log, in the order the
frames were received (= the order a live service sees them):

* ``behind_imu_ms``: the newest primary-IMU autopilot time received so far minus the
  sample's own time. > 0: the sample is older than IMU data already processed, so a
  filter running on arrival must fuse it in the past (the delayed-measurement path);
  ≤ 0: it is ahead of the IMU and simply waits for the filter's clock.
* ``link_delay_ms``: receive time minus autopilot time, minus that stream's smallest
  value (the transport + scheduling delay above the fastest frame of the stream).
* ``reordered``: samples older than the previous sample of the same stream (a link
  that reorders within one stream; the time base drops those as ``late``).

Real data: the 10 Hz ArduPlane tlog and every ``alfa_2hz/*.tlog`` (receive stamps
are the companion's ROS receive times for the first; the rebuilt 2.5 Hz ones were
written in time order, so their figures describe the autopilot's stamping only).
Simulated: a ``pattern`` flight at 50 and 200 Hz through ``companion.sim``'s link
model (``[telemetry] link_latency_s`` + exponential ``link_jitter_s``, FIFO per
stream). Per log also ``gnss_fix_lag_vs_nav_s``: how much later GPS_RAW_INT's
stamps are than the instants its velocity describes, measured against the
autopilot's time-stamped GLOBAL_POSITION_INT velocity after the time base
(``companion/ekf/gnss_nav_lag.py``, ``[ekf] gnss_nav_lag``). Prints one JSON object
(percentiles in ms).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from companion.replay import open_input  # noqa: E402
from companion.samples import ImuSample, stream_key  # noqa: E402

QUANTILES = (50, 90, 99, 100)


def _pct(values, q):
    v = sorted(values)
    return v[min(len(v) - 1, int(round(q / 100.0 * (len(v) - 1))))]


def measure(path: Path) -> dict:
    """Per stream: behind-IMU and link-delay percentiles (ms), reorder count."""
    source, batches, _ = open_input(path)
    behind = defaultdict(list)
    delay = defaultdict(list)
    last = {}
    reordered = defaultdict(int)
    primary = None
    newest_imu = -math.inf
    try:
        for samples in batches:
            for s in samples:
                if not (math.isfinite(s.time_s) and math.isfinite(s.log_time_s)):
                    continue
                key = stream_key(s)
                if key in last and s.time_s < last[key]:
                    reordered[key] += 1
                last[key] = max(s.time_s, last.get(key, -math.inf))
                delay[key].append(s.log_time_s - s.time_s)
                if isinstance(s, ImuSample):
                    primary = s.instance if primary is None else primary
                    if s.instance == primary:
                        newest_imu = max(newest_imu, s.time_s)
                        continue
                if math.isfinite(newest_imu):
                    behind[key].append(newest_imu - s.time_s)
    finally:
        source.close()
    out = {}
    for key in sorted(delay):
        d = delay[key]
        base = min(d)
        row = {"n": len(d), "reordered": reordered.get(key, 0)}
        row["link_delay_ms"] = {f"p{q}": round(1e3 * (_pct(d, q) - base), 1) for q in QUANTILES}
        if behind.get(key):
            b = behind[key]
            row["behind_imu_ms"] = {f"p{q}": round(1e3 * _pct(b, q), 1) for q in QUANTILES}
            row["share_behind_imu"] = round(sum(1 for x in b if x > 0) / len(b), 3)
        out[key] = row
    return out


def gnss_fix_lag_vs_nav(path: Path):
    """GPS_RAW_INT's lateness against GLOBAL_POSITION_INT, as the EKF would measure it."""
    from companion.ekf import EkfConfig
    from companion.ekf.gnss_nav_lag import nav_lag_of
    from companion.timebase import TimeAligner

    source, batches, _ = open_input(path)
    aligner = TimeAligner()
    try:
        aligned = (o for samples in batches for s in samples for o in aligner.push(s))
        lag = nav_lag_of(aligned, EkfConfig(gnss_nav_lag=True))
    finally:
        source.close()
    return None if lag is None else round(lag, 3)


def simulated(seconds: float, imu_hz: float, tmp: Path) -> dict:
    import dataclasses

    from companion.sim import simulate
    from companion.sim.scenario import load_scenario

    sc = load_scenario("pattern")
    sc = dataclasses.replace(sc, telemetry=dataclasses.replace(sc.telemetry, imu_hz=imu_hz))
    res = simulate(sc, duration_s=seconds, seed=3, out_path=tmp / f"sim_{int(imu_hz)}.tlog")
    tel = sc.telemetry
    return {"link_latency_s": tel.link_latency_s, "link_jitter_s": tel.link_jitter_s,
            "sample_jitter_s": tel.sample_jitter_s, "streams": measure(res.tlog_path),
            "gnss_fix_lag_vs_nav_s": gnss_fix_lag_vs_nav(res.tlog_path)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-sim", action="store_true", help="real logs only")
    ap.add_argument("--sim-seconds", type=float, default=60.0)
    args = ap.parse_args()
    from real_data import real_data_dir

    REAL_DIR = real_data_dir()
    result = {"real": {}, "sim": {}}
    logs = sorted(REAL_DIR.glob("*.tlog")) + sorted((REAL_DIR / "alfa_2hz").glob("*.tlog"))
    for p in logs:
        result["real"][p.name] = measure(p)
        result["real"][p.name]["gnss_fix_lag_vs_nav_s"] = gnss_fix_lag_vs_nav(p)
    if not args.no_sim:
        with tempfile.TemporaryDirectory() as tmp:
            for hz in (50.0, 200.0):
                result["sim"][f"pattern_{int(hz)}hz"] = simulated(args.sim_seconds, hz, Path(tmp))
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
