"""Issue 15's reassociated EKF forms against the forms they replaced, on the same inputs.

Tolerance identity (not bit for bit, unless said): each test states its tolerance.
The old forms are copied here verbatim as the reference.
"""

import math
import random

import numpy as np

from companion.ekf import EkfConfig
from companion.ekf.attitude import AttitudeEkf
from companion.ekf.component import _finite3
from companion.ekf.gnss_track import GnssTrackHistory
from companion.ekf.gnss_validation import GnssValidator
from companion.ekf.kalman_forms import inverse, joseph_update, largest_eigenvalue_2x2
from companion.ekf.rotations import (dcm_body_to_ned, dcm_from_quat, euler_from_quat, quat_conj,
                                     quat_conj_mul, quat_from_euler, quat_mul, quat_normalize, wrap_pi)
from companion.ekf.state_trig import StateTrig


def _spd(rng, n, scale=1e-2):
    A = rng.normal(size=(n, n)) * scale
    P = A @ A.T + np.eye(n) * scale * scale
    return 0.5 * (P + P.T)


def _old_joseph(x, P, H, y, R, mask):
    """The update as _masked_update / update_linear wrote it before."""
    S = H @ P @ H.T + R
    SI = 1.0 / S if S.shape[0] == 1 else np.linalg.inv(S)
    K = P @ H.T @ SI
    if mask is not None:
        K = K * mask
    I_KH = np.eye(P.shape[0]) - K @ H
    return x + K @ y, I_KH @ P @ I_KH.T + K @ R @ K.T, S


def test_joseph_update_equals_the_five_product_form():
    """6-9 states, 1-3 rows, optimal and masked gains: x and P within 1e-12 of ‖P‖,
    and P⁺ exactly symmetric."""
    rng = np.random.default_rng(11)
    checked = 0
    for n in (6, 7, 8, 9):
        for m in (1, 2, 3):
            for k in range(60):
                P = _spd(rng, n)
                x = rng.normal(size=(n, 1))
                H = np.zeros((m, n))
                cols = rng.choice(n, size=min(n, 3), replace=False)
                H[:, cols] = rng.normal(size=(m, len(cols)))
                R = _spd(rng, m, 1e-1)
                y = rng.normal(size=(m, 1)) * 0.1
                mask = None
                if k % 2:
                    mask = np.ones((n, 1))
                    mask[rng.choice(n, size=2, replace=False), 0] = 0.0
                x_old, P_old, S_old = _old_joseph(x, P, H, y, R, mask)
                B = P @ H.T
                S = H @ B + R
                x_new, P_new = joseph_update(x, P, B, S, inverse(S), y, mask)
                scale = np.abs(P).max()
                assert np.abs(P_new - P_old).max() <= 1e-12 * scale
                assert np.abs(x_new - x_old).max() <= 1e-12 * max(np.abs(x).max(), 1.0)
                assert np.array_equal(P_new, P_new.T)
                checked += 1
    assert checked == 4 * 3 * 60


def test_largest_eigenvalue_2x2_equals_eigvalsh():
    rng = np.random.default_rng(12)
    for _ in range(3000):
        P = _spd(rng, 4, float(rng.uniform(1e-3, 10.0)))
        for i in (0, 2):
            ref = float(np.linalg.eigvalsh(P[i:i + 2, i:i + 2]).max())
            assert abs(largest_eigenvalue_2x2(P, i) - ref) <= 1e-13 * ref


def _old_euler_rate_terms(roll, pitch, cos_floor):
    sr, cr = math.sin(roll), math.cos(roll)
    cp = math.cos(pitch)
    if abs(cp) < cos_floor:
        cp = math.copysign(cos_floor, cp if cp != 0.0 else 1.0)
    sp = math.sin(pitch)
    return sr, cr, sp, cp, sp / cp


def test_state_trig_is_the_same_doubles_and_follows_the_state():
    """Bit for bit against the expressions it caches; a state written in place (no
    revision bump) is never answered from the cache."""
    rng = random.Random(13)
    floor = math.cos(math.radians(85.0))
    trig = StateTrig(floor)
    for _ in range(2000):
        state = [rng.uniform(-math.pi, math.pi), rng.choice((rng.uniform(-1.5, 1.5), 1.56, -1.5707)),
                 rng.uniform(-math.pi, math.pi), 0.0, 0.0, 0.0]
        for _ in range(2):  # the second ask comes from the cache
            assert trig.terms(state) == _old_euler_rate_terms(state[0], state[1], floor)
            assert trig.quat(state) == quat_from_euler(*state[:3])


def test_predicted_quaternion_seed_is_the_state_quaternion():
    """After a prediction the cached q(Θ) is the rotated quaternion, not quat_from_euler
    of the new angles: the same rotation to 1e-15 (either sign)."""
    rng = np.random.default_rng(14)
    ekf = AttitudeEkf(EkfConfig())
    ekf.initialize((0.3, -0.2, -9.8))
    for _ in range(2000):
        ekf.predict(tuple(rng.normal(size=3) * 0.8), float(rng.uniform(0.002, 0.05)))
        q_seed = ekf.quat()
        q_ref = quat_from_euler(*ekf.angles())
        d = min(max(abs(a - b) for a, b in zip(q_seed, q_ref)), max(abs(a + b) for a, b in zip(q_seed, q_ref)))
        assert d <= 1e-15 * 4


def test_dcm_from_quat_equals_dcm_of_its_euler_angles():
    rng = random.Random(15)
    for _ in range(5000):
        q = quat_normalize(tuple(rng.gauss(0.0, 1.0) for _ in range(4)))
        a, b = dcm_from_quat(q), dcm_body_to_ned(*euler_from_quat(q))
        assert max(abs(a[i][j] - b[i][j]) for i in range(3) for j in range(3)) <= 1e-13


def test_quat_conj_mul_is_bit_identical():
    rng = random.Random(16)
    for _ in range(3000):
        a = tuple(rng.gauss(0.0, 1.0) for _ in range(4))
        b = tuple(rng.gauss(0.0, 1.0) for _ in range(4))
        assert quat_conj_mul(a, b) == quat_mul(quat_conj(a), b)


def _old_fit(data, time_s):
    t = data[:, 0] - time_s
    vander = np.column_stack([np.ones_like(t), t, t * t])
    coeffs, *_ = np.linalg.lstsq(vander, data[:, 1:], rcond=None)
    return coeffs[0]


def test_gnss_validation_fit_equals_lstsq():
    """Normal equations against lstsq on 4-10 Hz tracks up to 5 km out: within 1e-9 m."""
    rng = np.random.default_rng(17)
    cfg = EkfConfig()
    for _ in range(400):
        val = GnssValidator(cfg)
        rate = float(rng.choice((4.0, 5.0, 10.0)))
        p0 = rng.uniform(-5000.0, 5000.0, size=3)
        v = rng.normal(size=3) * 20.0
        a = rng.normal(size=3) * 2.0
        t0 = float(rng.uniform(0.0, 1000.0))
        for i in range(int(2.5 * rate)):
            t = t0 + i / rate
            ned = p0 + v * (t - t0) + 0.5 * a * (t - t0) ** 2 + rng.normal(size=3) * 0.5
            new = val.predict(t)
            if new is not None:
                old = _old_fit(val._history.array, t)
                assert np.abs(new - old).max() <= 1e-9
            val.check(t, tuple(ned))


def test_finite3_rejects_what_the_element_checks_rejected():
    good = [(0.0, 1.0, -2.0), [1e300, -1e300, 5.0], np.array([0.1, 0.2, 0.3])]
    bad = [(math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (0.0, 0.0, -math.inf), (1.0, 2.0), (1.0, 2.0, 3.0, 4.0),
           None, (None, 0.0, 0.0), "abc", 3.0]
    for v in good:
        assert _finite3(v) and _finite3((0.0, 0.0, 0.0), v)
    for v in bad:
        assert not _finite3(v) and not _finite3((0.0, 0.0, 0.0), v)


def _old_rates(hist, t, timeout, min_speed):
    """component._speed_rate and _track_rate as they were."""
    if len(hist) < 2 or t - hist[-1][0] > timeout:
        return 0.0, None
    t0, v0, c0, h0 = hist[0]
    t1, v1, c1, h1 = hist[-1]
    speed = (v1 - v0) / (t1 - t0) if t1 - t0 >= 0.5 else 0.0
    if t1 - t0 < 0.5 or min(h0, h1) < min_speed:
        return speed, None
    return speed, wrap_pi(c1 - c0) / (t1 - t0)


def test_gnss_track_rates_equal_the_per_sample_forms():
    """Bit for bit at every IMU sample between 4-10 Hz fixes, with slow legs, dropouts
    and a clock step back."""
    rng = random.Random(18)
    track = GnssTrackHistory(timeout_s=1.0, min_speed_m_s=3.0)
    t, checked = 100.0, 0
    for _ in range(600):
        t += rng.choice((0.1, 0.2, 0.25, 0.25, 1.7)) if rng.random() > 0.01 else -30.0
        speed = rng.choice((1.0, 2.5, 20.0, 25.0))
        course = rng.uniform(-math.pi, math.pi)
        track.add(t, (speed * math.cos(course), speed * math.sin(course), rng.gauss(0.0, 1.0)))
        for k in range(5):
            ts = t + 0.05 * k + rng.choice((0.0, 0.9))
            assert track.rates(ts) == _old_rates(track._fixes, ts, 1.0, 3.0)
            checked += 1
    assert checked == 3000


def _old_normalize(x):
    pitch = x[1, 0]
    if abs(pitch) > 0.5 * math.pi:
        pitch = wrap_pi(pitch)
        if abs(pitch) > 0.5 * math.pi:
            x[1, 0] = math.copysign(math.pi, pitch) - pitch
            x[0, 0] += math.pi
            x[2, 0] += math.pi
        else:
            x[1, 0] = pitch
    x[0, 0] = wrap_pi(x[0, 0])
    x[2, 0] = wrap_pi(x[2, 0])


def test_normalize_on_floats_is_bit_identical():
    rng = np.random.default_rng(19)
    ekf = AttitudeEkf(EkfConfig())
    ekf.initialize((0.0, 0.0, -9.8))
    for _ in range(3000):
        x = rng.normal(size=(7, 1)) * np.array([[4.0], [3.0], [5.0], [1], [1], [1], [1]])
        ref = x.copy()
        _old_normalize(ref)
        ekf._filter.x = x
        ekf._normalize()
        assert np.array_equal(ekf._filter.x, ref)


def test_one_sample_filter_step_is_the_accumulators_to_one_ulp():
    """delayed._propagate takes a step that one (sub-)sample covers as (ω, dt) directly;
    the accumulator gave (ω·dt)/dt: the same to one rounding."""
    from companion.ekf.preintegration import FilterRateAccumulator
    rng = random.Random(20)
    acc = FilterRateAccumulator(50.0)
    for _ in range(3000):
        g = tuple(rng.gauss(0.0, 1.0) for _ in range(3))
        dt = rng.uniform(0.02, 0.5)
        assert acc.add(g, dt, 0.0)
        mean, span, _ = acc.take((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        assert span == dt
        assert all(abs(m - w) <= 2.3e-16 * abs(w) for m, w in zip(mean, g))


def test_gravity_jacobian_in_closed_form_equals_the_central_differences():
    """C and h the same doubles; the columns within 1e-9·‖w‖ of the ±1e-6 rad differences
    (their own truncation and rounding error is of that size)."""
    from companion.ekf.gravity_jacobian import gravity_h_jacobian, gravity_h_jacobian_analytic
    rng = random.Random(21)
    for _ in range(5000):
        angles = (rng.uniform(-math.pi, math.pi), rng.uniform(-1.55, 1.55), rng.uniform(-math.pi, math.pi))
        w = (rng.gauss(0.0, 3.0), rng.gauss(0.0, 3.0), rng.gauss(-9.8, 2.0))
        c_ref, h_ref, cols_ref = gravity_h_jacobian(*angles, w)
        c, h, cols = gravity_h_jacobian_analytic(*angles, w)
        assert c == c_ref and h == h_ref
        norm = math.sqrt(sum(v * v for v in w))
        assert max(abs(a - b) for ca, cb in zip(cols, cols_ref) for a, b in zip(ca, cb)) <= 1e-9 * norm


def test_joseph_update_returns_a_symmetric_P_from_an_asymmetric_one():
    """review20c F1: the prediction's rounding asymmetry must not survive the update
    (it accumulated to 2e-9 relative over a 30-minute flight)."""
    from companion.ekf.kalman_forms import inverse, joseph_update

    rng = np.random.default_rng(5)
    A = rng.normal(size=(9, 9))
    P = A @ A.T + 9 * np.eye(9)
    P[2, 5] += 1e-9  # an asymmetry
    H = np.zeros((1, 9))
    H[0, 2] = 1.0
    B = P @ H.T
    S = H @ P @ H.T + np.array([[0.5]])
    _, P_new = joseph_update(np.zeros((9, 1)), P, B, S, inverse(S), np.array([[0.3]]))
    assert np.array_equal(P_new, P_new.T)
    assert np.all(np.linalg.eigvalsh(P_new) > 0)


def test_gnss_fit_on_two_tight_bursts_of_fixes_falls_back_to_lstsq():
    """review20c F2: fixes at 100, 100+ε, 101, 101+ε s flying north at 10 m/s; the
    normal equations were 6 m off at ε = 0.1 µs and singular at 1 ns."""
    from companion.ekf.gnss_validation import GnssValidator

    for eps in (1e-3, 1e-7, 1e-9):
        v = GnssValidator()
        for t in (100.0, 100.0 + eps, 101.0, 101.0 + eps):
            v._history.append((t, 10.0 * (t - 100.0), 0.0, 0.0))
        assert abs(v.predict(102.0)[0] - 20.0) < 1e-3, eps
