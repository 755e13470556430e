"""The EKF at any IMU rate (issue 13): long intervals integrated in full, gaps beyond
``max_dt_s`` re-initialise (counted), the GNSS-gravity measurement model and start."""

import math

import numpy as np

from companion.ekf import EkfConfig
from companion.ekf.attitude import AttitudeEkf
from companion.ekf.gnss_gravity import G0, triad
from companion.ekf.rotations import dcm_body_to_ned
from companion.ekf.synthetic import Segment, SensorErrors, angle_error, run_component, simulate_flight
from companion.samples import ImuSample

NO_ERRORS = SensorErrors(gyro_noise_rad_s=0.0, accel_noise_m_s2=0.0, gps_noise_m=0.0,
                         gps_alt_noise_m=0.0, gps_vel_noise_m_s=0.0)
TURNS = [Segment(20.0, 0.0, 0.0, 25.0), Segment(25.0, 12.0, 0.0, 25.0), Segment(15.0, 0.0, 2.0, 25.0),
         Segment(25.0, -15.0, 0.0, 25.0), Segment(15.0, 0.0, 0.0, 25.0)]


def _flight(rate_hz):
    return simulate_flight(TURNS, imu_rate_hz=rate_hz, gps_rate_hz=2.5, errors=NO_ERRORS, seed=1,
                           ramp_s=8.0)


def test_2_5_hz_and_50_hz_of_the_same_motion_agree_within_the_interpolation_bound():
    """The same coordinated-turn flight sampled at 50 Hz and at 2.5 Hz (exact IMU and
    GNSS, same GNSS samples). Linear interpolation of the rate between samples has,
    per interval of length dt, the trapezoidal error |∫(ω - ω_lin)| ≤ dt³/12·max|ω̈|;
    the filter's aiding (GNSS gravity, heading) removes an angle error with a time
    constant T_c (≤ 5 s here), so at most T_c/dt such errors add up:
    bound = T_c·dt²/12·max|ω̈| (+ the 50 Hz run's own error). Before issue 13 the
    2.5 Hz run integrated 0.1 s of every 0.4 s (`max_dt_s` clamp): tens of degrees."""
    fast, slow = _flight(50.0), _flight(2.5)
    run_fast, run_slow = run_component(fast.samples), run_component(slow.samples)
    gyro = np.array([s.gyro_rad_s for s in fast.imu])
    t_fast = np.array([s.time_s for s in fast.imu])
    wdd = np.max(np.abs(np.gradient(np.gradient(gyro, t_fast, axis=0), t_fast, axis=0)))
    dt, t_c = 0.4, 5.0
    bound_deg = math.degrees(t_c * dt * dt / 12.0 * wdd)
    m = run_slow.t > 25.0
    for axis in ("roll", "pitch"):
        fast_at_slow = np.interp(run_slow.t[m], run_fast.t, getattr(run_fast, axis))
        diff = np.degrees(angle_error(getattr(run_slow, axis)[m], fast_at_slow))
        mf = run_fast.t > 25.0
        truth_err = np.degrees(angle_error(getattr(run_fast, axis)[mf], fast.truth_at(axis, run_fast.t[mf])))
        assert np.sqrt(np.mean(diff ** 2)) < bound_deg + np.sqrt(np.mean(truth_err ** 2)), axis
        assert np.max(np.abs(diff)) < 3.0 * bound_deg + 1.0, axis
    assert bound_deg < 5.0  # the bound itself is a meaningful one for this motion
    assert run_slow.component.diagnostics()["counters"]["long_gap_reinit"] == 0


def test_gap_longer_than_max_dt_reinitialises_and_says_so():
    flight = simulate_flight([Segment(30.0, 0.0, 0.0, 20.0)], imu_rate_hz=10.0, errors=NO_ERRORS, seed=2)
    cut = [s for s in flight.samples if not (12.0 < s.time_s < 13.6)]  # a 1.6 s hole
    run = run_component(cut, config=EkfConfig(max_dt_s=1.0))
    diag = run.component.diagnostics()
    assert diag["counters"]["long_gap_reinit"] == 1
    assert diag["last_reinit"]["gap_s"] > 1.5 and "max_dt_s" in diag["last_reinit"]["reason"]
    assert np.isfinite(run.roll[-1])  # and it started again
    # the same gap inside the limit is integrated, not reset
    run2 = run_component(cut, config=EkfConfig(max_dt_s=2.0))
    assert run2.component.diagnostics()["counters"]["long_gap_reinit"] == 0


def _turn_state(bank_deg=40.0, pitch_deg=4.0, yaw_deg=70.0, speed=25.0):
    """A coordinated level turn: attitude, NED acceleration and the specific force."""
    roll, pitch, yaw = math.radians(bank_deg), math.radians(pitch_deg), math.radians(yaw_deg)
    a_c = G0 * math.tan(roll)  # centripetal, towards the right wing (turn to the right)
    a_ned = np.array([-math.sin(yaw) * a_c, math.cos(yaw) * a_c, 0.0])
    w_ned = a_ned - np.array([0.0, 0.0, G0])
    c_bn = np.array(dcm_body_to_ned(roll, pitch, yaw))
    f_body = c_bn.T @ w_ned
    v_ned = speed * np.array([math.cos(yaw), math.sin(yaw), 0.0])
    return (roll, pitch, yaw), w_ned, f_body, v_ned


def test_gnss_gravity_model_is_exact_in_a_turn_and_corrects_a_tilt_error():
    """eq. (2) of gnss_gravity: zero innovation at the true attitude in a 40° turn,
    where the accelerometer alone (eq. 17) would read 40° of roll as level."""
    (roll, pitch, yaw), w_ned, f_body, _ = _turn_state()
    ekf = AttitudeEkf(EkfConfig())
    ekf.set_attitude(roll, pitch, yaw, math.radians(5.0), math.radians(10.0))
    inn = ekf.update_gnss_gravity(f_body, w_ned, np.eye(3) * 0.3 ** 2)
    assert np.allclose(inn.innovation, 0.0, atol=1e-9)
    assert abs(ekf.roll - roll) < 1e-9 and abs(ekf.pitch - pitch) < 1e-9
    ekf.set_attitude(roll - math.radians(8.0), pitch + math.radians(3.0), yaw,
                     math.radians(10.0), math.radians(10.0))
    for _ in range(20):
        ekf.update_gnss_gravity(f_body, w_ned, np.eye(3) * 0.3 ** 2)
    # one vector fixes two of the three angles: the tilt error is removed, a rotation
    # about w^n itself (here a pitch/yaw mix at 40° of bank) is left to the heading
    c_bn = np.array(dcm_body_to_ned(ekf.roll, ekf.pitch, ekf.yaw))
    predicted = c_bn.T @ w_ned
    cos = predicted @ f_body / (np.linalg.norm(predicted) * np.linalg.norm(f_body))
    assert math.degrees(math.acos(min(cos, 1.0))) < 1.5  # from 8.5° (ψ is masked)
    assert abs(math.degrees(ekf.roll - roll)) < 0.5


def test_triad_start_recovers_attitude_in_a_turn():
    (roll, pitch, yaw), w_ned, f_body, v_ned = _turn_state()
    got = triad(f_body, w_ned, v_ned)
    # body x along the velocity up to the pitch (no sideslip): roll and yaw exact,
    # pitch taken from the gravity direction (primary vector)
    # (body x is pitched 4° above the velocity: the secondary vector's projection
    # normal to w^n then tilts the solution by up to θ·sin φ in pitch)
    tol = math.radians(0.1)
    assert abs(got[0] - roll) < tol
    assert abs(got[1] - pitch) < pitch * math.sin(roll)  # ≤ θ·sin φ of the secondary
    assert abs(math.remainder(got[2] - yaw, 2 * math.pi)) < pitch * math.sin(roll) / math.cos(roll)


def test_first_estimate_within_seconds_while_manoeuvring():
    """No steady window at all (a turn from the first sample): the filter starts from
    the GNSS gravity direction within a second, with its σ, close to the truth."""
    flight = simulate_flight([Segment(40.0, 15.0, 0.0, 25.0)], imu_rate_hz=2.5, gps_rate_hz=2.5,
                             errors=SensorErrors(), seed=3, ramp_s=0.1)
    run = run_component(flight.samples)
    first = run.t[np.isfinite(run.roll)][0]
    assert first - run.t[0] < 2.0
    diag = run.component.diagnostics()
    assert diag["init_source"] == "gnss" and all(s > 0 for s in diag["attitude_sigma_rad"])
    m = np.isfinite(run.roll)
    err = np.degrees(angle_error(run.roll[m], flight.truth_at("roll", run.t[m])))
    assert np.sqrt(np.mean(err ** 2)) < 3.0
    assert isinstance(flight.imu[0], ImuSample)
