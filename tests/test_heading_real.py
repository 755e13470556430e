"""Heading after an AHRS loss on two real 2.5 Hz flights (alfa_2hz: no airspeed, baro or
magnetometer), scored against the recorded yaw from the loss + 5 s, as
benchmarks/bench_rates.py does.

The GNSS course is off the recorded yaw by the crab angle there (6-9° RMS); the EKF's
heading from the air-relative velocity with the circle-fit wind
(companion/ekf/wind_circle.py) and §2.7 with the wind learned across the AHRS heading
(estimators/wind.CrossTrackWind) are not. Bounds: bench_rates.py --only real with the
defaults (2026-12-17) gave virtual heading 3.73° / 2.96° (EKF 4.31° / 3.67°); on main
(course-aided EKF, no wind without airspeed) 6.76° / 7.84° (EKF 6.96° / 7.83°).
"""

import csv
import json
import math

import numpy as np
import pytest
from real_data import ALFA_2HZ_DIR, require

#: flight -> bound on the virtual and on the EKF heading RMS after the loss, deg
FLIGHTS = {
    "alfa_engine__2018-07-30-17-36-35": 5.0,
    "alfa_ailerons__2018-10-05-14-37-22_2": 5.0,
}


def _columns(path):
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
    def col(name):
        return np.array([float(r[name]) if r.get(name) else math.nan for r in rows])
    return col


def _rms_wrapped(a, b):
    e = (a - b + 180.0) % 360.0 - 180.0
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean(e * e))), e.size


@pytest.mark.parametrize("stem", sorted(FLIGHTS))
def test_heading_after_ahrs_loss_on_2_5_hz_flight(stem, tmp_path):
    from companion.replay import replay_log

    log = require(ALFA_2HZ_DIR / f"{stem}.tlog")
    duration = json.loads((ALFA_2HZ_DIR / f"{stem}.meta.json").read_text())["duration_s"]
    loss = round(0.3 * duration, 1)
    summary = replay_log(log, tmp_path, injections=[f"ahrs:loss@{loss}"])
    assert summary["component_errors"] == {}
    col = _columns(tmp_path / "estimates.csv")
    t = col("time_boot_s")
    after = t - t[0] >= loss + 5.0
    ref = col("ref_yaw_deg")[after]
    virtual, n = _rms_wrapped(col("heading_deg")[after], ref)
    ekf, _ = _rms_wrapped(col("ekf_yaw_deg")[after], ref)
    course, _ = _rms_wrapped(col("heading_gps_course_deg")[after], ref)
    assert n > 0.9 * after.sum()  # availability
    bound = FLIGHTS[stem]
    assert course > 6.0  # the crab angle really is there on these flights
    assert virtual < bound and ekf < bound, (virtual, ekf, course)
    # the blend is not worse than the EKF alone by more than the 10 %
    assert virtual < 1.1 * ekf, (virtual, ekf)
