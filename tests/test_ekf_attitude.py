"""Attitude EKF (eq. 15-19) and dynamics detector (eq. 20-22) on synthetic truth."""

import dataclasses
import math

import numpy as np
import pytest

from companion.ekf import AttitudeEkf, DynamicsDetector, EkfConfig
from companion.ekf.accel_gravity import accel_h
from companion.ekf.rotations import (dcm_body_to_ned, euler_from_quat, propagate_euler,
                                     quat_from_euler)
from companion.ekf.synthetic import (Segment, SensorErrors, angle_error, rms, run_component,
                                     simulate_flight)

DEG = math.pi / 180.0


def _err_deg(run, flight, axis, mask):
    truth = flight.truth_at(axis, run.t)
    est = getattr(run, axis)
    return np.degrees(angle_error(est[mask], truth[mask]))


def test_euler_rate_jacobian_matches_finite_differences():
    """F = I + A·T of eq. (16) against numerical derivatives of the exact step."""
    cfg = EkfConfig(att_course_bias_state=False)  # the six states of eq. (15)
    ekf = AttitudeEkf(cfg)
    ekf.initialize((0.0, 0.0, -9.81))
    x0 = np.array([0.3, -0.4, 1.0, 0.01, -0.02, 0.005])
    ekf._filter.x = x0.reshape(6, 1).copy()
    gyro = (0.2, -0.1, 0.3)
    dt = 1e-3
    ekf.predict(gyro, dt)
    F = ekf._filter.F.copy()

    def step(x):
        r = [(gyro[i] - x[3 + i]) * dt for i in range(3)]
        return np.array(list(propagate_euler(x[0], x[1], x[2], *r)) + list(x[3:]))

    num = np.zeros((6, 6))
    for j in range(6):
        h = np.zeros(6)
        h[j] = 1e-6
        num[:, j] = (step(x0 + h) - step(x0 - h)) / 2e-6
    assert np.allclose(F, num, atol=1e-6)


def test_exact_propagation_equals_eq16_for_small_steps():
    roll, pitch, yaw = 0.4, 0.3, 2.0
    w = np.array([0.1, -0.2, 0.15])
    dt = 1e-4
    sr, cr, tp, sec = math.sin(roll), math.cos(roll), math.tan(pitch), 1 / math.cos(pitch)
    E = np.array([[1, sr * tp, cr * tp], [0, cr, -sr], [0, sr * sec, cr * sec]])
    expected = np.array([roll, pitch, yaw]) + dt * E @ w  # eq. (16)
    got = np.array(propagate_euler(roll, pitch, yaw, *(w * dt)))
    assert np.allclose(got, expected, atol=1e-8)


def test_accel_measurement_model_is_frd_gravity_direction():
    for roll, pitch in ((0.0, 0.0), (0.5, -0.3), (-1.0, 0.7)):
        c = np.array(dcm_body_to_ned(roll, pitch, 0.3))
        f_body = c.T @ np.array([0.0, 0.0, -1.0])  # specific force at rest, in g
        x = np.array([[roll], [pitch], [0.3], [0], [0], [0]])
        assert np.allclose(accel_h(x)[:, 0], f_body, atol=1e-12)


def test_static_level_converges_and_aids():
    flight = simulate_flight([Segment(60.0, speed_m_s=0.0)], imu_rate_hz=25.0,
                             errors=SensorErrors(gyro_bias_rad_s=(0.004, -0.003, 0.0)), seed=2)
    run = run_component(flight.samples)
    late = run.t > 20.0
    assert rms(_err_deg(run, flight, "roll", late)) < 0.3
    assert rms(_err_deg(run, flight, "pitch", late)) < 0.3
    assert run.aiding[late].mean() > 0.9  # static: the detector lets the accelerometer aid
    assert np.all(np.isnan(run.yaw))  # no GNSS speed > 3 m/s: heading never initialised


def test_steady_turn_gates_accel_off_and_keeps_attitude():
    segs = [Segment(40.0, speed_m_s=25.0), Segment(60.0, turn_rate_deg_s=12.0, speed_m_s=25.0),
            Segment(20.0, speed_m_s=25.0)]
    flight = simulate_flight(segs, imu_rate_hz=25.0, seed=3)
    # thesis §2.1.2 as printed: no kinematic compensation, the detector alone protects
    run = run_component(flight.samples, config=EkfConfig(centripetal_compensation=False))
    in_turn = (run.t > 45.0) & (run.t < 95.0)
    true_roll = np.degrees(flight.truth_at("roll", run.t[in_turn]))
    assert true_roll.mean() > 25.0  # it really is a steep, steady turn
    assert run.aiding[in_turn].mean() < 0.02  # eq. (20-22) gate the accelerometer off
    assert rms(_err_deg(run, flight, "roll", in_turn)) < 1.0
    assert rms(_err_deg(run, flight, "pitch", in_turn)) < 1.0


def test_ungated_turn_would_be_wrong():
    """The same turn with the detector disabled (huge thresholds) pulls the roll
    towards zero: what the detector is protecting against."""
    segs = [Segment(30.0, speed_m_s=25.0), Segment(40.0, turn_rate_deg_s=12.0, speed_m_s=25.0)]
    flight = simulate_flight(segs, imu_rate_hz=25.0, seed=3)
    cfg = EkfConfig(centripetal_compensation=False, dyn_accel_threshold_g=10.0,
                    dyn_gyro_threshold_deg_s=1000.0, dyn_heading_rate_threshold_deg_s=1000.0,
                    att_gnss_gravity=False, att_accel_gate_nis=0.0)  # the thesis's path alone
    run = run_component(flight.samples, config=cfg)
    in_turn = (run.t > 45.0) & (run.t < 70.0)
    assert rms(_err_deg(run, flight, "roll", in_turn)) > 5.0
    # the innovation gate on eq. 17 (issue H4) alone holds most of the bank
    run = run_component(flight.samples, config=dataclasses.replace(cfg, att_accel_gate_nis=13.8))
    assert rms(_err_deg(run, flight, "roll", in_turn)) < 2.0  # 0.98° (ungated: > 5°)
    # with the GNSS-gravity measurement (issue 13) the same ungated turn stays right
    run = run_component(flight.samples, config=EkfConfig(
        centripetal_compensation=False, dyn_accel_threshold_g=10.0,
        dyn_gyro_threshold_deg_s=1000.0, dyn_heading_rate_threshold_deg_s=1000.0))
    assert rms(_err_deg(run, flight, "roll", in_turn)) < 1.0


def test_compensated_turn_can_aid():
    """With the kinematic compensation the accelerometer is a valid gravity reference
    in a coordinated turn, so relaxed thresholds do not hurt."""
    segs = [Segment(30.0, speed_m_s=25.0), Segment(40.0, turn_rate_deg_s=12.0, speed_m_s=25.0)]
    flight = simulate_flight(segs, imu_rate_hz=25.0, seed=3)
    cfg = EkfConfig(centripetal_compensation=True, dyn_gyro_threshold_deg_s=1000.0,
                    dyn_heading_rate_threshold_deg_s=1000.0)
    run = run_component(flight.samples, config=cfg)
    in_turn = (run.t > 45.0) & (run.t < 70.0)
    assert run.aiding[in_turn].mean() > 0.9
    assert rms(_err_deg(run, flight, "roll", in_turn)) < 1.0


def test_gyro_bias_converges():
    bias = (0.02, -0.015, 0.01)  # rad/s: ~1.1, 0.9, 0.6 deg/s
    segs = [Segment(30.0, speed_m_s=0.0), Segment(40.0, speed_m_s=25.0),
            Segment(30.0, turn_rate_deg_s=8.0, speed_m_s=25.0), Segment(80.0, speed_m_s=25.0)]
    flight = simulate_flight(segs, imu_rate_hz=25.0, errors=SensorErrors(gyro_bias_rad_s=bias), seed=4)
    run = run_component(flight.samples)
    final = run.bias[-1]
    assert np.all(np.abs(final - np.asarray(bias)) < 0.1 * DEG), np.degrees(final)
    late = run.t > 120.0
    assert rms(_err_deg(run, flight, "yaw", late)) < 2.0  # GNSS heading + bias: yaw holds


def test_heading_from_gnss_only_above_3_m_s():
    segs = [Segment(30.0, speed_m_s=2.5), Segment(30.0, speed_m_s=10.0)]
    flight = simulate_flight(segs, imu_rate_hz=25.0, seed=5, ramp_s=1.0)
    run = run_component(flight.samples)
    assert np.all(np.isnan(run.yaw[run.t < 28.0]))  # eq. (19): 2.5 m/s is too slow
    late = run.t > 45.0
    assert np.all(np.isfinite(run.yaw[late]))
    assert rms(_err_deg(run, flight, "yaw", late)) < 2.0


def test_steep_manoeuvre_through_vertical_does_not_blow_up():
    """A pull through θ = 90° (half loop): eq. (16) is singular there; the exact
    propagation + bounded Jacobian keep everything finite and correct."""
    cfg = EkfConfig()
    ekf = AttitudeEkf(cfg)
    ekf.initialize((0.0, 0.0, -9.80665))
    dt = 0.01
    q_rate = 30.0 * DEG
    for _ in range(int(6.0 / dt)):  # 180° of pitch rotation
        ekf.predict((0.0, q_rate, 0.0), dt)
        assert np.all(np.isfinite(ekf._filter.x)) and np.all(np.isfinite(ekf.P))
    # after a half loop the aircraft is inverted, heading reversed: (180, 0, 180)
    got = np.array(dcm_body_to_ned(ekf.roll, ekf.pitch, ekf.yaw))
    want = np.array(dcm_body_to_ned(math.pi, 0.0, math.pi))
    assert np.allclose(got, want, atol=1e-6)
    assert np.max(np.sqrt(np.diag(ekf.P)[:2])) < 1.0  # covariance stays bounded
    ekf.update_accel((0.0, 0.0, 9.80665))  # inverted: gravity reads +z
    assert np.all(np.isfinite(ekf._filter.x))


def test_dynamics_detector_window():
    det = DynamicsDetector(EkfConfig(dyn_window_s=0.5))
    t = 0.0
    for _ in range(30):  # 0.3 s steady: not yet
        det.update_gyro(t, 0.0, 0.0)
        det.update_accel(t, 9.80665)
        t += 0.01
    assert not det.evaluate(t)
    for _ in range(30):
        det.update_gyro(t, 0.0, 0.0)
        det.update_accel(t, 9.80665)
        t += 0.01
    assert det.evaluate(t)
    det.update_accel(t, 9.80665 * 1.3)  # condition 1 violated once
    assert not det.evaluate(t + 0.49)
    assert det.reason == "accel"
    assert det.evaluate(t + 0.51)
    det.update_gyro(t + 0.6, 0.5, 0.0)  # condition 2
    assert not det.evaluate(t + 0.7) and det.reason == "gyro"
    det.update_gyro(t + 1.2, 0.0, 0.2)  # condition 3
    assert not det.evaluate(t + 1.3) and det.reason == "heading_rate"


def test_quaternion_euler_round_trip():
    for roll, pitch, yaw in ((0.1, 0.2, 0.3), (-2.0, 1.2, -3.0), (3.0, -0.5, 1.0)):
        assert np.allclose(euler_from_quat(quat_from_euler(roll, pitch, yaw)), (roll, pitch, yaw))


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_bad_imu_samples_are_counted_not_fatal(bad):
    from companion.samples import ImuSample
    flight = simulate_flight([Segment(5.0, speed_m_s=0.0)], imu_rate_hz=25.0, seed=6)
    samples = list(flight.samples)
    samples.insert(100, ImuSample(1.0, 1.0, (bad, 0.0, -9.8), (0.0, bad, 0.0)))
    run = run_component(samples)
    assert run.component.counters["bad_samples"] == 1
    assert np.isfinite(run.roll[-1])


@pytest.mark.parametrize("name", ["att_accel_gate_nis", "att_gnss_gravity_gate_nis"])
@pytest.mark.parametrize("bad", [-5.0, 0.01, 0.999, float("inf"), float("nan")])
def test_a_chi_square_gate_is_off_or_a_finite_bound_of_at_least_one(name, bad):
    """review21c: -5 and 0.01 (reject nearly everything) and inf were accepted."""
    with pytest.raises(ValueError, match=name):
        EkfConfig(**{name: bad})
    assert getattr(EkfConfig(**{name: 0.0}), name) == 0.0  # 0: no gate
    assert getattr(EkfConfig(**{name: 1.0}), name) == 1.0


@pytest.mark.parametrize("timeout_s", [10.0, 0.0])
def test_the_eq17_gate_lets_a_wrong_state_back_after_its_timeout(timeout_s):
    """review21c (gate_lockout): an EKF 15° off in roll with a converged P, level
    flight, no GNSS: every eq. 17 update was rejected for 144 s. A 10 s run of
    rejections now inflates the roll/pitch variance (accel_gravity.GateTimeout)."""
    cfg = EkfConfig(att_accel_gate_timeout_s=timeout_s)
    ekf = AttitudeEkf(cfg)
    level = (0.0, 0.0, -9.81)
    for k in range(3000):  # converge P on the right, level state
        ekf.predict((0.0, 0.0, 0.0), 0.02)
        ekf.update_accel(level, k * 0.02, cfg.att_accel_gate_nis)
    ekf._filter.x[0, 0] = math.radians(15.0)  # now off (a manoeuvre the detector passed)
    first = None
    for k in range(50 * 60):
        ekf.predict((0.0, 0.0, 0.0), 0.02)
        if ekf.update_accel(level, 60.0 + k * 0.02, cfg.att_accel_gate_nis) is not None:
            first = k * 0.02 if first is None else first
    if timeout_s:
        assert first is not None and first <= timeout_s + 0.1, first
        assert abs(ekf.roll) < math.radians(1.0) and ekf.accel_gate.inflations == 1
    else:  # no timeout: locked out for the minute
        assert first is None and abs(ekf.roll) > math.radians(14.0)
