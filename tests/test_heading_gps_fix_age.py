"""§2.7's heading is the heading at the held GPS fix, carried to the epoch (issue 13).

The GPS velocity is held between fixes, so without the carry a heading built from it
lags a turn by ψ̇·age (20 °/s × up to 1 s at 1 Hz GPS): blended with the EKF's heading
at the epoch, the lag went into the virtual heading (real 10 Hz log, ekf-course-bias:
virtual 3.52° vs the EKF's 3.07°, §2.7 itself 5.59°, best matching the recorded yaw
0.3 s earlier).
"""

import math

import numpy as np
import pytest

from companion.estimators.synthetic import Segment, kinematic_flight, run_pipeline

TURN = math.radians(20.0)


@pytest.fixture(scope="module")
def turning_flight():
    legs = [Segment(60, 25.0), Segment(18, 25.0, TURN), Segment(20, 25.0), Segment(18, 25.0, -TURN),
            Segment(20, 25.0)]
    return kinematic_flight(legs, imu_rate_hz=50.0, wind_ne=(3.0, -4.0), gps_rate_hz=1.0, seed=1)


def _turn_errors_deg(flight, snaps, key):
    t = np.array([s.time_s for s in snaps if s.values.get(key) is not None])
    v = np.array([s.values[key] for s in snaps if s.values.get(key) is not None])
    yaw = np.unwrap(flight.truth["yaw"])
    rate = np.gradient(yaw, flight.truth["t"])
    turning = np.abs(np.interp(t, flight.truth["t"], rate)) > 0.9 * TURN
    err = (v - flight.at("yaw", t) + np.pi) % (2 * np.pi) - np.pi
    return np.degrees(err[turning])


def test_gps_wind_heading_does_not_lag_a_turn_between_fixes(turning_flight):
    _, snaps = run_pipeline(turning_flight.samples)
    err = _turn_errors_deg(turning_flight, snaps, "heading_gps_wind")
    assert err.size > 100
    # without the carry: 14.2° RMS, 22.8° max (up to ψ̇·1 s behind just before a fix);
    # with it 2.2° / 3.2°: left is §2.7's model error, the air velocity's azimuth is off
    # the body heading by ≈ α·sin φ in a 42° bank
    assert float(np.max(np.abs(err))) < 5.0, np.percentile(np.abs(err), [50, 90, 100])
    assert float(np.sqrt(np.mean(err ** 2))) < 3.5


def test_virtual_heading_after_ahrs_loss_follows_the_turn(turning_flight):
    _, snaps = run_pipeline(turning_flight.samples, drop=[("ahrs", 70.0)])
    after = [s for s in snaps if s.time_s >= 75.0]
    err = _turn_errors_deg(turning_flight, after, "heading")
    assert err.size > 100
    # without the carry 9.9°, with it 2.7° (§2.7 blended with the compass: no EKF in this core)
    assert float(np.sqrt(np.mean(err ** 2))) < 4.0, np.percentile(np.abs(err), [50, 90, 100])
