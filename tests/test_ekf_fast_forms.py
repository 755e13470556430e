"""The EKF's faster forms (issue 15) against the forms they replaced, on the same inputs:
the same doubles, bit for bit (``==`` on floats, ``array_equal`` on arrays)."""

import math
import random

import numpy as np

from companion.ekf import EkfConfig
from companion.ekf.attitude import AttitudeEkf
from companion.ekf.gravity_jacobian import gravity_h_jacobian
from companion.ekf.output_age import OutputAgeLimit
from companion.ekf.rotations import (dcm_body_to_ned, quat_from_rotvec, quat_mul, quat_mul_rotvec,
                                     quat_normalize, wrap_pi)


def _old_gravity_h3(roll, pitch, yaw, w_ned):
    (c00, c01, c02), (c10, c11, c12), (c20, c21, c22) = dcm_body_to_ned(roll, pitch, yaw)
    w0, w1, w2 = w_ned
    return (sum((c00 * w0, c10 * w1, c20 * w2)), sum((c01 * w0, c11 * w1, c21 * w2)),
            sum((c02 * w0, c12 * w1, c22 * w2)))


def _old_gravity_jacobian(angles, w_ned):
    """The central differences as update_gnss_gravity computed them before."""
    H = np.zeros((3, 3))
    for j in range(3):
        ap, am = list(angles), list(angles)
        ap[j] += 1e-6
        am[j] -= 1e-6
        H[:, j] = [(hp - hm) / 2e-6 for hp, hm in zip(_old_gravity_h3(*ap, w_ned), _old_gravity_h3(*am, w_ned))]
    return dcm_body_to_ned(*angles), _old_gravity_h3(*angles, w_ned), H


def test_gravity_jacobian_equals_seven_dcm_calls():
    rng = random.Random(3)
    for _ in range(2000):
        angles = (rng.uniform(-math.pi, math.pi), rng.uniform(-1.5, 1.5), rng.uniform(-math.pi, math.pi))
        w = (rng.gauss(0.0, 3.0), rng.gauss(0.0, 3.0), rng.gauss(-9.8, 2.0))
        c_old, h_old, H_old = _old_gravity_jacobian(angles, w)
        c, h, columns = gravity_h_jacobian(*angles, w)
        assert c == c_old
        assert h == h_old
        assert np.array_equal(np.array(columns).T, H_old)


def test_quat_mul_rotvec_equals_the_three_calls():
    rng = random.Random(4)
    for scale in (1.0, 1e-3, 1e-9, 1e-13, 0.0):  # the last two: the small-angle branch
        for _ in range(500):
            q = quat_normalize(tuple(rng.gauss(0.0, 1.0) for _ in range(4)))
            r = tuple(rng.gauss(0.0, scale) for _ in range(3))
            assert quat_mul_rotvec(q, *r) == quat_normalize(quat_mul(q, quat_from_rotvec(*r)))


def _old_limit(gaps, fixed_s, intervals, ceiling_s):
    gaps = sorted(gaps)
    n = len(gaps)
    median = gaps[n // 2] if n % 2 else 0.5 * (gaps[n // 2 - 1] + gaps[n // 2])
    by_interval = min(intervals * median, ceiling_s)
    return max(fixed_s, by_interval) if math.isfinite(by_interval) else fixed_s


def test_output_age_limit_equals_the_sorted_median_every_sample():
    """Rates crossing the fixed limit (0.5 s / 1.5 = 3.3 Hz) both ways, dropouts, jitter."""
    rng = random.Random(5)
    age = OutputAgeLimit(0.5, 1.5, ceiling_s=1.0)
    window, t, checked = [], 0.0, 0
    age.on_imu(t)
    for block in range(40):
        period = rng.choice((0.02, 0.1, 0.3, 1 / 3.0, 0.4, 0.5))
        for _ in range(rng.randint(3, 30)):
            gap = period * rng.uniform(0.8, 1.2) if rng.random() > 0.05 else rng.uniform(1.0, 1.5)
            last, t = t, t + gap
            age.on_imu(t)
            if 0.0 < t - last <= 1.0:  # (the gap as the class sees it)
                window = (window + [t - last])[-OutputAgeLimit.WINDOW:]
                assert age.limit_s == _old_limit(window, 0.5, 1.5, 1.0)
                checked += 1
    assert checked > 300


def _old_predict_P(ekf, P, gyro, dt, q_extra):
    """P of the prediction as built before: F from one nested assignment, Q = Q_base·T."""
    roll, pitch, yaw, bx, by, bz = ekf._filter.x[:6, 0].tolist()
    q, r = gyro[1] - by, gyro[2] - bz
    sr, cr, sp, cp, tp = ekf._euler_rate_terms(roll, pitch)
    qs_rc, qc_rs, sec = q * sr + r * cr, q * cr - r * sr, 1.0 / cp
    F = np.eye(ekf.n)
    F[:3, :6] = (
        [1.0 + qc_rs * tp * dt, qs_rc * sec * sec * dt, 0.0, -dt, -sr * tp * dt, -cr * tp * dt],
        [-qs_rc * dt, 1.0, 0.0, 0.0, -cr * dt, sr * dt],
        [qc_rs * sec * dt, qs_rc * sp * sec * sec * dt, 1.0, 0.0, -sr * sec * dt, -cr * sec * dt])
    Q = np.diag([ekf._q_angle] * 3 + [ekf._q_bias] * 3 + ekf._extra_q) * dt
    if ekf.i_crab is not None:
        Q[ekf.i_crab, ekf.i_crab] += ekf._crab_per_turn * abs(qs_rc * sec) * dt
    if q_extra > 0.0:
        for i in range(3):
            Q[i, i] += q_extra
    return F, np.dot(F, P).dot(F.T) + Q


def test_attitude_prediction_equals_the_nested_form():
    """Six, seven (course bias) and eight (wind) states, with and without q_extra."""
    rng = np.random.default_rng(6)
    for cfg in (EkfConfig(att_course_bias_state=False), EkfConfig(), EkfConfig(att_wind_states=True)):
        ekf = AttitudeEkf(cfg)
        ekf.initialize((0.3, -0.2, -9.8))
        for k in range(300):
            A = rng.normal(size=(ekf.n, ekf.n)) * 1e-3
            ekf._filter.P = A @ A.T + np.eye(ekf.n) * 1e-4
            ekf._filter.x[:6, 0] = [wrap_pi(rng.normal() * 2), rng.uniform(-1.5, 1.5),
                                    wrap_pi(rng.normal() * 2)] + list(rng.normal(size=3) * 1e-3)
            gyro = tuple(rng.normal(size=3) * 0.5)
            dt = float(rng.uniform(0.004, 0.05))
            q_extra = float(rng.uniform(0.0, 1e-5)) if k % 2 else 0.0
            F_old, P_old = _old_predict_P(ekf, ekf._filter.P, gyro, dt, q_extra)
            ekf.predict(gyro, dt, q_extra)
            assert np.array_equal(ekf._filter.F, F_old)
            assert np.array_equal(ekf._filter.P, P_old)


def test_scalar_inverse_is_lapacks():
    """The 1×1 innovation covariance is inverted as 1/S: LAPACK's inverse is that division."""
    rng = random.Random(7)
    for _ in range(20000):
        s = math.exp(rng.uniform(-60.0, 60.0)) * rng.choice((1.0, -1.0))
        assert np.linalg.inv(np.array([[s]]))[0, 0] == 1.0 / s
