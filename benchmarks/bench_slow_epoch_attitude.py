"""What the live ATTITUDE of a slow epoch's IMU sample is worth: the fast path's value
(sent before the slow epoch's work, ``Core.fast_before_slow``, issue 15) or the slow
epoch's own (sent after the frontend's epoch, ``Core.fast_first``).

    python3 benchmarks/bench_slow_epoch_attitude.py [--seconds 150] [--no-real] [--flights N]

Drives the chain as the live service does (``on_fast`` = every ATTITUDE) with the
autopilot's AHRS lost from ``LOSS_S`` on (the virtual attitude then comes from the EKF
and the analytical estimators, the case where the two differ): simulated flights at
250 (PX4, ATTITUDE capped at 50 Hz), 50 and 10 Hz IMU scored against the simulator's
truth; the real 10 Hz log and the alfa_2hz flights (2.5 Hz IMU) against the recorded
(never injected) attitude. Prints, per flight and mode, the RMS / max error (deg) of
roll, pitch and heading over every ATTITUDE after the loss and over those of slow
epochs only (the only ones that differ), and whether the fast path is ahead there
(``ahead``: the core's rule, an IMU at least twice the slow rate;
``fast_path_at_any_rate``: without that rule). One JSON object.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

#: the AHRS is lost this long after the log's start
LOSS_S = 40.0
SIM_FLIGHTS = (("px4_highrate", 3), ("turns_calm", 5), ("rate_sweep", 7), ("pattern", 11))
AXES = (("roll", "roll_deg"), ("pitch", "pitch_deg"), ("heading", "yaw_deg"))


def _samples(path):
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log

    source, decoder = open_log(path), Decoder()
    samples = [s for m, t in source for s in decoder.decode(m, t)]
    source.close()
    return samples


def _run(samples, before_slow: bool, min_ratio=None):
    """Every FastOutput (time, roll, pitch, heading, slow) and the recorded attitude."""
    from companion.chain import SampleChain
    from companion.config import config_from_mapping
    from companion.inject import parse_injections

    from companion.samples import AttitudeSample

    ref, out = [], []

    def on_reference(a):
        if isinstance(a, AttitudeSample):  # (GPS samples come too: the track reference)
            ref.append((a.time_s, a.roll_rad, a.pitch_rad, a.yaw_rad))

    chain = SampleChain(config_from_mapping({}), parse_injections([f"ahrs:loss@{LOSS_S}"]),
                        on_reference=on_reference,
                        on_fast=lambda f: out.append((f.time_s, f.values.get("roll"),
                                                      f.values.get("pitch"),
                                                      f.values.get("heading"), f.slow)))
    chain.core.fast_first = True
    chain.core.fast_before_slow = before_slow
    if min_ratio is not None:
        chain.core.fast_ahead_min_ratio = min_ratio
    for sample in samples:
        chain.push(sample)
    chain.flush()
    loss_at = chain.injector.log_start_s() + LOSS_S
    return out, ref, loss_at, chain.core.fast_before_slow_active()


def _errors(out, truth_of, loss_at):
    """Per axis: errors (deg) of every output after the loss, and of slow-epoch ones."""
    rows = [r for r in out if r[0] > loss_at + 3.0]
    t = np.array([r[0] for r in rows])
    slow = np.array([r[4] for r in rows], dtype=bool)
    res = {}
    for i, (axis, _col) in enumerate(AXES, start=1):
        v = np.array([math.nan if r[i] is None else math.degrees(r[i]) for r in rows])
        err = (v - truth_of(axis, t) + 180.0) % 360.0 - 180.0
        res[axis] = {"all": _stats(err), "slow_epochs": _stats(err[slow])}
    return res


def _stats(err):
    ok = err[np.isfinite(err)]
    if ok.size == 0:
        return None
    return {"rms": round(float(np.sqrt(np.mean(ok * ok))), 4),
            "max": round(float(np.max(np.abs(ok))), 3), "n": int(ok.size)}


def _compare(samples, truth_of):
    entry = {}
    for mode, before, ratio in (("slow_values", False, None), ("fast_path_first", True, None),
                                ("fast_path_at_any_rate", True, 0.0)):
        out, ref, loss_at, ahead = _run(samples, before, ratio)
        entry[mode] = _errors(out, truth_of(ref), loss_at)
        if before and ratio is None:
            entry["ahead"] = ahead
    return entry


def _sim_truth(truth_csv):
    from companion.sim.truth import read_truth_csv, truth_at

    truth = read_truth_csv(truth_csv)
    cols = dict(AXES)
    return lambda _ref: (lambda axis, t: truth_at(truth, t, cols[axis]))


def _recorded(ref):
    """The recorded attitude (deg) interpolated at the outputs' times."""
    r = np.array(ref)
    t = r[:, 0]
    series = {"roll": np.degrees(r[:, 1]), "pitch": np.degrees(r[:, 2]),
              "heading": np.degrees(np.unwrap(r[:, 3]))}

    def at(axis, times):
        y = np.interp(times, t, series[axis])
        y = np.where((times >= t[0]) & (times <= t[-1]), y, np.nan)
        return np.mod(y, 360.0) if axis == "heading" else y
    return at


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=150.0, help="simulated flight length")
    ap.add_argument("--no-real", action="store_true", help="simulated flights only")
    ap.add_argument("--flights", type=int, default=10, help="alfa_2hz flights (0: none)")
    args = ap.parse_args()
    from companion.sim import simulate
    from real_data import alfa_tlog, real_data_dir

    result = {"loss_s": LOSS_S, "sim": {}, "real": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for scenario, seed in SIM_FLIGHTS:
            flight = simulate(scenario, duration_s=args.seconds, seed=seed,
                              out_path=Path(tmp) / f"{scenario}.tlog")
            result["sim"][scenario] = _compare(_samples(flight.tlog_path),
                                               _sim_truth(flight.truth_path))
            print(scenario, "done", file=sys.stderr)
    if not args.no_real:
        logs = [alfa_tlog()] + sorted((real_data_dir() / "alfa_2hz").glob("*.tlog"))[:args.flights]
        for path in logs:
            if path.exists():
                result["real"][path.stem] = _compare(_samples(path), _recorded)
                print(path.stem, "done", file=sys.stderr)
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
