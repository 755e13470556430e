"""False and true acceptances of the AHRS-referenced GNSS fix lag (issue 13,
``companion/ekf/gnss_ahrs_lag.py``; review20b's cases), on synthetic streams.

    python benchmarks/bench_gnss_ahrs_lag.py [--seeds N] [--minutes M]

Prints JSON, per case, how many runs accepted a lag and the lags accepted:

* **hover / ground**: no true motion, level attitude, an IMU with vibration noise and a
  GNSS velocity with noise, at 2.5 Hz IMU / 1 Hz GPS, 10/5 Hz and 50/5 Hz (the receiver
  has no lag: every acceptance is false);
* **noisy lag-free turns**: the tests' coordinated turn reversals
  (``tests/test_ekf_gnss_ahrs_lag._synthetic``) with 0.3 and 1 m/s² accelerometer noise,
  no lag (every acceptance is false);
* **noisy lagged turns**: the same with a 0.15 s receiver lag (acceptances should be
  0.15 s).

The real 10 Hz log without GLOBAL_POSITION_INT is measured by ``bench_robust.py
--logs alfa_10hz --variants no_global_position_int``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.ekf import EkfConfig  # noqa: E402
from companion.ekf.gnss_ahrs_lag import AhrsFixLag  # noqa: E402
from tests.test_ekf_gnss_ahrs_lag import _synthetic  # noqa: E402  (the tests' own flights)

G = 9.80665
HOVER_CASES = (  # name, IMU Hz, GPS Hz, accel noise m/s², velocity noise m/s
    ("ground_2.5hz_imu_quiet", 2.5, 1.0, 0.05, 0.05),
    ("ground_2.5hz_imu_noisy", 2.5, 1.0, 0.3, 0.1),
    ("hover_50hz_imu_vibration_2", 50.0, 5.0, 2.0, 0.1),
    ("hover_10hz_imu_vibration_1", 10.0, 5.0, 1.0, 0.05),
)
TURN_RATES = ((10.0, 10.0, 5.0), (50.0, 10.0, 5.0))  # IMU, ATTITUDE, GPS Hz


def hover(imu_hz, fix_hz, accel_noise, vel_noise, seconds, seed):
    """The lag accepted at the end (or None) of a motionless, vibrating vehicle."""
    rng = np.random.default_rng(seed)
    est = AhrsFixLag.from_config(EkfConfig())
    t_imu, t_att, t_fix = 0.0, 0.0, 1.0 / fix_hz
    while t_imu < seconds:
        nxt = min(t_imu, t_att, t_fix)
        if nxt == t_imu:
            est.add_imu(t_imu, (rng.normal(0, accel_noise), rng.normal(0, accel_noise),
                                -G + rng.normal(0, accel_noise)))
            t_imu += 1.0 / imu_hz
        elif nxt == t_att:
            est.add_attitude(t_att, 0.0, 0.0, 0.0)
            t_att += 0.1
        else:
            est.add_fix(t_fix, rng.normal(0, vel_noise), rng.normal(0, vel_noise), vel_noise)
            t_fix += 1.0 / fix_hz
    return est.lag_s


def summarise(lags):
    accepted = [round(x, 3) for x in lags if x is not None]
    return {"runs": len(lags), "accepted": len(accepted), "lags_s": accepted}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--minutes", type=float, default=10.0, help="hover/ground length")
    ap.add_argument("--turn-seconds", type=float, default=300.0)
    args = ap.parse_args(argv)
    out = {"benchmark": "gnss_ahrs_lag", "hover_ground_no_lag": {}, "turns_no_lag": {},
           "turns_lag_0.15_s": {}}
    for name, imu_hz, fix_hz, accel, vel in HOVER_CASES:
        out["hover_ground_no_lag"][name] = summarise(
            [hover(imu_hz, fix_hz, accel, vel, args.minutes * 60.0, seed)
             for seed in range(args.seeds)])
    for imu_hz, att_hz, fix_hz in TURN_RATES:
        for accel in (0.3, 1.0):
            key = f"imu_{imu_hz:g}hz_gps_{fix_hz:g}hz_accel_noise_{accel:g}"
            for lag, group in ((0.0, "turns_no_lag"), (0.15, "turns_lag_0.15_s")):
                out[group][key] = summarise(
                    [_synthetic(lag, seconds=args.turn_seconds, imu_hz=imu_hz, att_hz=att_hz,
                                fix_hz=fix_hz, noise=0.1, seed=seed, accel_noise=accel).lag_s
                     for seed in range(args.seeds)])
    false = sum(c["accepted"] for g in ("hover_ground_no_lag", "turns_no_lag")
                for c in out[g].values())
    found = [x for c in out["turns_lag_0.15_s"].values() for x in c["lags_s"]]
    out["false_acceptances"] = false
    out["lagged_runs_found_within_0.03_s"] = sum(abs(x - 0.15) <= 0.03 for x in found)
    out["lagged_runs"] = sum(c["runs"] for c in out["turns_lag_0.15_s"].values())
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
