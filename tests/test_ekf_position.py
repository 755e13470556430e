"""Position/velocity EKF (eq. 23-26) and GNSS validation (eq. 27-28), synthetic truth."""

import functools
import math

import numpy as np

from companion.ekf import EkfConfig, GnssValidator
from companion.ekf.geodesy import LocalTangentPlane
from companion.ekf.synthetic import Segment, SensorErrors, run_component, simulate_flight

SEGMENTS = [Segment(10.0, speed_m_s=0.0), Segment(40.0, speed_m_s=25.0),
            Segment(20.0, turn_rate_deg_s=6.0, speed_m_s=25.0), Segment(50.0, speed_m_s=25.0)]
ERRORS = SensorErrors(gyro_bias_rad_s=(0.005, -0.004, 0.003), accel_bias_m_s2=(0.05, -0.05, 0.1))


@functools.lru_cache(maxsize=None)
def _flight(glitch=False, outage=False):
    return simulate_flight(SEGMENTS, imu_rate_hz=25.0, errors=ERRORS, seed=7,
                           gps_glitches=[(60.0, (40.0, 0.0, 0.0))] if glitch else (),
                           gps_outages=[(80.0, 110.0)] if outage else ())


@functools.lru_cache(maxsize=None)
def _run(config, **flight):
    return run_component(_flight(**flight).samples, config=config)


def _errors(run, flight):
    # the EKF's NED origin is the first (noisy) fix: express the truth in that frame
    offset = np.asarray(run.component._ltp.to_ned(*flight.origin))
    truth_p = np.stack([flight.truth_at(k, run.t) for k in ("pos_n", "pos_e", "pos_d")], axis=1) + offset
    truth_v = np.stack([flight.truth_at(k, run.t) for k in ("vel_n", "vel_e", "vel_d")], axis=1)
    return np.linalg.norm(run.pos - truth_p, axis=1), np.linalg.norm(run.vel - truth_v, axis=1)


def _at(run, values, t):
    return values[np.searchsorted(run.t, t)]


def test_validator_accepts_smooth_track_and_rejects_outlier():
    v = GnssValidator(EkfConfig(gnss_validation_threshold_m=10.0))
    rng = np.random.default_rng(0)
    for k in range(20):  # 5 Hz, accelerating turn-like motion + 0.5 m noise
        t = 0.2 * k
        p = (25.0 * t + 0.5 * t * t, 3.0 * t * t, 0.0)
        assert v.check(t, tuple(np.asarray(p) + rng.normal(0, 0.5, 3)))
    t = 4.0
    assert not v.check(t, (25.0 * t + 0.5 * t * t + 30.0, 3.0 * t * t, 0.0))  # eq. (28)
    assert v.rejected == 1 and v.last_deviation_m > 25.0
    assert v.check(4.2, (25.0 * 4.2 + 0.5 * 4.2 ** 2, 3.0 * 4.2 ** 2, 0.0))


def test_validator_recovers_after_a_real_jump():
    v = GnssValidator(EkfConfig())
    for k in range(10):
        assert v.check(0.2 * k, (0.0, 0.0, 0.0))
    jumped = (100.0, 0.0, 0.0)
    accepted = [v.check(2.0 + 0.2 * k, jumped) for k in range(20)]
    assert not accepted[0]
    assert accepted[-1]  # history expired: the new position is taken, no lock-out


def test_tangent_plane_round_trip():
    ltp = LocalTangentPlane(math.radians(40.0), math.radians(-80.0), 300.0)
    ned = (1234.0, -567.0, 8.0)
    back = ltp.to_ned(*ltp.to_geodetic(*ned))
    assert np.allclose(back, ned, atol=1e-6)
    # 0.001° of latitude is ~111 m
    n, _, _ = ltp.to_ned(math.radians(40.001), math.radians(-80.0), 300.0)
    assert abs(n - 111.0) < 0.5


def _glitch_runs(config):
    return _flight(), _run(EkfConfig()), _run(config, glitch=True)


def test_position_tracks_gnss_and_glitch_is_rejected():
    flight, clean, run = _glitch_runs(EkfConfig())
    comp = run.component
    assert comp.counters["gnss_rejected"] == 1 and clean.component.counters["gnss_rejected"] == 0
    i = np.searchsorted(run.t, 60.3)
    assert np.linalg.norm(run.pos[i] - clean.pos[i]) < 0.5  # the 40 m glitch did not get in
    pos_err, _ = _errors(run, flight)
    airborne = run.t > 30.0
    assert np.sqrt(np.mean(pos_err[airborne] ** 2)) < 1.5
    innov = comp.diagnostics()["innovations"]
    assert innov["gnss_pos"]["dof"] == 3 and innov["gnss_pos"]["nis"] >= 0.0


def test_without_validation_the_glitch_gets_in():
    _, clean, run = _glitch_runs(EkfConfig(gnss_validation_threshold_m=1e6))
    assert run.component.counters["gnss_rejected"] == 0
    i = np.searchsorted(run.t, 60.3)
    assert np.linalg.norm(run.pos[i] - clean.pos[i]) > 5.0


def test_gnss_outage_drift_is_bounded_and_recovers():
    flight = _flight(outage=True)
    # Appendix A.2's velocity process noise (5 m/s/√s) makes v^b noisy; the drift
    # bound below is for the lower setting documented in docs/ekf.md.
    run = _run(EkfConfig(pos_q_vel_m_s=0.5), outage=True)
    pos_err, vel_err = _errors(run, flight)
    assert run.component.counters["perfect_updates"] > 100  # 5 Hz over 30 s
    assert _at(run, pos_err, 79.0) < 3.0
    drift = _at(run, pos_err, 109.9)
    # 30 s of dead reckoning over 750 m with a 0.05 m/s² accel bias (≈0.3° of pitch
    # error): bounded at 10 % of the distance flown (measured ~47 m)
    assert 1.0 < drift < 75.0
    assert _at(run, vel_err, 109.9) < 4.0  # measured ~2.7 m/s
    assert _at(run, pos_err, 115.0) < 3.0  # back on GNSS


def test_zero_perfect_measurement_drifts_vertically_at_angle_of_attack():
    """The thesis's v_z^b = 0 assumes no body-z velocity; at α = 3° it is 1.3 m/s,
    which the held pseudo-measurement keeps and the zero one turns into a climb."""
    flight = _flight(outage=True)
    held = _run(EkfConfig(pos_q_vel_m_s=0.5), outage=True)
    zero = _run(EkfConfig(pos_q_vel_m_s=0.5, perfect_measurement_hold=False), outage=True)
    i = np.searchsorted(held.t, 109.9)
    true_d = flight.truth_at("pos_d", held.t[i:i + 1])[0] + held.component._ltp.to_ned(*flight.origin)[2]
    assert abs(zero.pos[i, 2] - true_d) > 20.0
    assert abs(held.pos[i, 2] - true_d) < 10.0
