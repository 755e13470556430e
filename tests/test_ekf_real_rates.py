"""The EKF on real flights at GCS telemetry rates (alfa_2hz: ~2.5 Hz IMU, 4 Hz GPS, no
air data) against the recorded attitude, and its first estimate on a 30 s flight.

Bounds: measured with the defaults (benchmarks/bench_rates.py, docs/ekf.md) plus a
margin; before issue 13 these flights gave 15-20° roll RMS (the 0.1 s step clamp)
and the 30 s flight no EKF value at all.
"""

import math

import numpy as np
import pytest
from real_data import ALFA_2HZ_DIR, require

from companion.testing.tlog import tlog_excerpt

#: flight -> (roll, pitch) RMS bound over the whole flight, deg. Measured with the
#: defaults (bench_rates.py "ekf_whole_flight", 2026-12-17): 3.01/2.80 and 3.01/2.42
#: (attitude carried to the epoch, yaw consider term); before that 3.81/2.74 and
#: 4.14/2.21; before issue 13: 15.3/10.3 and 20.5/11.0 (after the AHRS loss)
FLIGHTS = {
    "alfa_engine__2018-07-30-17-36-35": (3.6, 3.3),
    "alfa_ailerons__2018-10-05-14-37-22_2": (3.6, 2.9),
}


@pytest.mark.parametrize("stem", sorted(FLIGHTS))
def test_ekf_tracks_recorded_attitude_on_2_5_hz_flight(stem, tmp_path):
    from companion.replay import replay_log

    log = require(ALFA_2HZ_DIR / f"{stem}.tlog")
    summary = replay_log(log, tmp_path)
    scores = summary["estimators"]
    roll, pitch = scores["ekf_roll_deg"], scores["ekf_pitch_deg"]
    bound_roll, bound_pitch = FLIGHTS[stem]
    assert roll["availability"] > 0.95 and pitch["availability"] > 0.95
    assert roll["rms_deg"] < bound_roll, roll
    assert pitch["rms_deg"] < bound_pitch, pitch
    assert summary["component_errors"] == {}


def test_first_estimate_with_sigma_within_seconds_on_a_30_s_real_flight(tmp_path):
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log

    from companion.chain import SampleChain
    from companion.samples import GpsSample, ImuSample

    src = require(ALFA_2HZ_DIR / "alfa_no_failure__2018-09-11-14-41-38.tlog")
    log = tlog_excerpt(src, tmp_path / "first30.tlog", 0.0, 30.0)
    chain = SampleChain()
    decoder = Decoder()
    first_imu = first_gps = first_value = sigma = None
    values = 0
    for msg, log_time in open_log(log):
        for sample in decoder.decode(msg, log_time):
            if isinstance(sample, ImuSample) and first_imu is None:
                first_imu = sample.time_s
            if isinstance(sample, GpsSample) and sample.has_fix and first_gps is None:
                first_gps = sample.time_s
            for snap in chain.push(sample):
                if snap.values.get("ekf_roll") is not None:
                    values += 1
                    if first_value is None:
                        first_value = snap.time_s
                        sigma = snap.diagnostics["ekf"]["attitude_sigma_rad"]
    assert first_imu is not None and first_gps is not None
    assert first_value is not None, "no EKF value on a 30 s flight"
    assert first_value - max(first_imu, first_gps) < 3.0
    assert sigma is not None and len(sigma) == 3
    assert all(0.0 < s < math.radians(30.0) for s in sigma)
    assert values > 0.9 * 2.5 * 25  # and it stays available
    assert np.isfinite(first_value)
