"""The wind triangle from the GNSS ground velocity alone (companion/ekf/wind_circle.py):
constant wind, turns recover the crab angle; a straight leg keeps the wind withheld;
the EKF fed with it loses the crab angle that eq. (18) as printed carries."""

import dataclasses
import math

import numpy as np
import pytest

from companion.ekf import AttitudeEkf, EkfConfig
from companion.ekf.rotations import wrap_pi
from companion.ekf.wind_circle import CircleWind

G = 9.80665
WIND = (2.5, -1.5)  # m/s north, east (2.9 m/s: a crab of up to 9.5° at 18 m/s)
AIRSPEED = 18.0


def ground_velocity(psi, airspeed=AIRSPEED, wind=WIND):
    return airspeed * math.cos(psi) + wind[0], airspeed * math.sin(psi) + wind[1]


def circle(seconds=60.0, turn_deg_s=12.0, gnss_hz=4.0, noise=0.0, airspeed_wobble=0.0, seed=1):
    """(t, ψ, v_N, v_E) of a constant-rate turn, GNSS velocity noise and an 11 s
    air-speed oscillation optional (not in step with the 30 s circle: an air-speed
    change that follows the heading is indistinguishable from wind, eq. 1)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(int(seconds * gnss_hz)):
        t = k / gnss_hz
        psi = 0.4 + math.radians(turn_deg_s) * t
        va = AIRSPEED + airspeed_wobble * math.sin(2.0 * math.pi * t / 11.0)
        vn, ve = ground_velocity(psi, va)
        out.append((t, psi, vn + noise * rng.standard_normal(), ve + noise * rng.standard_normal()))
    return out


def test_turn_recovers_wind_and_crab_angle():
    fit = CircleWind()
    crabs, errors = [], []
    for t, psi, vn, ve in circle(noise=0.2, airspeed_wobble=0.5):
        fit.update(t, vn, ve)
        h = fit.heading(vn, ve)
        if t > 40.0:  # after more than one full circle (30 s at 12°/s)
            assert h is not None
            crabs.append(math.degrees(wrap_pi(math.atan2(ve, vn) - psi)))
            errors.append(math.degrees(wrap_pi(h[0] - psi)))
    wn, we, sigma = fit.wind()
    assert wn == pytest.approx(WIND[0], abs=0.4) and we == pytest.approx(WIND[1], abs=0.4)
    assert max(abs(c) for c in crabs) > 8.0  # the course really is 8+ degrees off
    assert max(abs(e) for e in errors) < 2.0  # ψ = course − crab within 2°
    assert sigma < fit.release_m_s


def test_straight_leg_leaves_the_wind_withheld():
    """One direction of flight fixes only the along-track part of (w, V_a): no wind,
    the heading stays the course (None here)."""
    fit = CircleWind()
    for t, psi, vn, ve in circle(turn_deg_s=0.0):
        fit.update(t, vn, ve)
    assert not fit.released and fit.wind() is None and fit.heading(10.0, 0.0) is None


def test_clock_going_back_keeps_the_wind():
    fit = CircleWind()
    for t, psi, vn, ve in circle():
        fit.update(t, vn, ve)
    before = fit.wind()
    for t, psi, vn, ve in circle(seconds=5.0):  # a reboot: time restarts at 0
        fit.update(t, vn, ve)
    assert fit.updates > 240 - 5 and fit.wind() is not None
    assert fit.wind()[0] == pytest.approx(before[0], abs=0.2)


def fly_ekf(use_circle, seconds=200.0, turn_deg_s=6.0, imu_hz=10.0, gnss_hz=4.0):
    """AttitudeEkf in a level turn; heading measurement = course (eq. 18) or the
    circle-fit air-relative heading. Heading errors over the last quarter, deg (A.2's
    10° heading noise makes the EKF slow to leave the crab-biased course it followed
    before the wind was released)."""
    ekf = AttitudeEkf(EkfConfig())
    ekf.initialize((0.0, 0.0, -G))
    fit = CircleWind()
    omega = math.radians(turn_deg_s)
    dt = 1.0 / imu_hz
    every = int(round(imu_hz / gnss_hz))
    errors = []
    for k in range(int(seconds * imu_hz)):
        t = (k + 1) * dt
        ekf.predict((0.0, 0.0, omega), dt)
        ekf.update_accel((0.0, 0.0, -G), t)
        if k % every:
            continue
        psi = 0.3 + omega * t
        vn, ve = ground_velocity(psi)
        fit.update(t, vn, ve)
        h = fit.heading(vn, ve) if use_circle else None
        ekf.update_heading(h[0] if h else math.atan2(ve, vn), t)
        if t > 0.75 * seconds:
            errors.append(math.degrees(wrap_pi(ekf.yaw - psi)))
    return np.array(errors)


def test_ekf_heading_loses_the_crab_angle_with_the_circle_wind():
    course = fly_ekf(False)
    air = fly_ekf(True)
    rms = lambda e: float(np.sqrt(np.mean(e ** 2)))  # noqa: E731
    assert rms(course) > 2.0  # the course's crab, smoothed by the 10° noise and b_gz
    assert rms(air) < 1.0 and rms(air) < 0.4 * rms(course)


def test_config_switch_and_validation():
    assert EkfConfig().att_wind_circle
    with pytest.raises(ValueError):
        dataclasses.replace(EkfConfig(), att_wind_circle_release_m_s=0.0)
    with pytest.raises(ValueError):
        dataclasses.replace(EkfConfig(), att_wind_circle_q_wind_m_s=-1.0)


def test_a_take_off_run_does_not_lock_the_fit_out():
    """Ground speed rising 5 → 18 m/s on a runway is on no slow circle: those fixes
    are skipped (ground-speed rate above MAX_SPEED_RATE) and the prior is set at the
    first steady fix, so the turn afterwards still gives the wind. (Before: the
    first, 5 m/s fix pinned c = V_a² near 25 m²/s² and the EKF heading of
    test_ekf_attitude.test_gyro_bias_converges was 10.8° off.)"""
    fit = CircleWind()
    t = 0.0
    for k in range(60):  # 15 s at 4 Hz, accelerating along the runway heading 0.4
        t = k / 4.0
        va = 5.0 + 13.0 * k / 59.0
        fit.update(t, *ground_velocity(0.4, va, wind=(0.0, 0.0)))
    for t2, psi, vn, ve in circle(seconds=60.0):
        fit.update(t + 0.25 + t2, vn, ve)
    wn, we, _ = fit.wind()
    assert wn == pytest.approx(WIND[0], abs=0.4) and we == pytest.approx(WIND[1], abs=0.4)
