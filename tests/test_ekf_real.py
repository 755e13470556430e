"""The real ArduPlane log (ALFA carbonZ, 10 Hz RAW_IMU) through the whole replay:
the independent AHRS must track the autopilot's recorded ATTITUDE.

Measured with the defaults (docs/ekf.md): roll RMS 1.7°, pitch 1.8°, yaw 6.2° over
the whole flight since issue 13 (GNSS-gravity aiding, start within 0.3 s; before:
5.3 / 3.6 / 6.2°, available 94 % of the epochs from the first steady window). The
flight is aggressive (roll rates to 117°/s sampled at 10 Hz, the accelerometer
may aid in only ~3 % of it), so the bounds are loose but far below what gyro
integration alone or a wrongly signed/timed filter gives (tens of degrees).
"""

import csv
import math

import numpy as np
import pytest

from real_data import ALFA_TLOG as LOG, require


@pytest.fixture(scope="module")
def replayed(tmp_path_factory):
    require(LOG)
    from companion.replay import replay_log

    out = tmp_path_factory.mktemp("ekf_real")
    summary = replay_log(LOG, out)
    with open(out / "estimates.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return summary, rows


def test_ekf_attitude_close_to_recorded_attitude(replayed):
    summary, _ = replayed
    scores = summary["estimators"]
    roll, pitch, yaw = scores["ekf_roll_deg"], scores["ekf_pitch_deg"], scores["ekf_yaw_deg"]
    assert roll["availability"] > 0.9 and pitch["availability"] > 0.9
    assert roll["rms_deg"] < 3.0, roll
    assert pitch["rms_deg"] < 3.0, pitch
    assert yaw["rms_deg"] < 9.0, yaw
    assert summary["component_errors"] == {}


def test_ekf_columns_are_plausible(replayed):
    _, rows = replayed

    def col(name):
        return np.array([float(r[name]) if r[name] else math.nan for r in rows])

    roll, pitch, yaw = col("ekf_roll_deg"), col("ekf_pitch_deg"), col("ekf_yaw_deg")
    ok = np.isfinite(roll)
    assert np.all(np.abs(roll[ok]) <= 180.0) and np.all(np.abs(pitch[ok]) <= 90.0)
    assert np.all((yaw[np.isfinite(yaw)] >= 0.0) & (yaw[np.isfinite(yaw)] < 360.0))
    aiding = col("ekf_accel_aiding")
    assert set(np.unique(aiding[np.isfinite(aiding)])) <= {0.0, 1.0}
    assert 0.0 < np.nanmean(aiding) < 0.5  # the detector does gate in this flight
    bias = np.stack([col(f"ekf_gyro_bias_{a}_deg_s") for a in "xyz"], 1)
    assert np.all(np.abs(bias[ok]) < 5.0)  # deg/s: bounded, no run-away
    # the autopilot's GNSS: position estimate exists and stays within the flight area
    pn, pe = col("ekf_pos_n_m"), col("ekf_pos_e_m")
    assert np.isfinite(pn).mean() > 0.8 and np.nanmax(np.hypot(pn, pe)) < 3000.0
