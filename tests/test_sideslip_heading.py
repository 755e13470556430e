"""The zero-sideslip heading (companion/sideslip.py, issue 13): in a banked turn with an
angle of attack the air velocity points off the nose, so §2.7, the GNSS course and
the wind learned without airspeed take it in the body x-z plane, not along ψ.

The reference is independent of the code under test: air velocities are built with
scipy's rotation from body-frame velocities (u, 0, w) at known Euler angles."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from companion.estimators.base import Inputs
from companion.estimators.config import EstimatorsConfig
from companion.estimators.heading import HeadingGpsCourse, HeadingGpsWind
from companion.estimators.wind import WindLearner
from companion.sideslip import heading_slope_per_roll, zero_sideslip_heading

OFF = EstimatorsConfig()  # the default: the paper's atan2 (real turns are not coordinated)
CFG = dataclasses.replace(OFF, heading_zero_sideslip=True)


def air_velocity_ned(roll, pitch, heading, speed, alpha):
    """NED air velocity of a body moving at ``speed`` with angle of attack ``alpha`` and
    no sideslip, at ZYX Euler angles (rad)."""
    body = speed * np.array([math.cos(alpha), 0.0, math.sin(alpha)])
    return Rotation.from_euler("ZYX", [heading, pitch, roll]).apply(body)


def _deg(a):
    return math.degrees(math.atan2(math.sin(a), math.cos(a)))


def test_heading_recovered_from_the_air_velocity_at_any_attitude():
    rng = np.random.default_rng(5)
    for _ in range(300):
        roll, pitch = rng.uniform(-1.0, 1.0), rng.uniform(-0.35, 0.35)
        heading, alpha = rng.uniform(-math.pi, math.pi), rng.uniform(-0.05, 0.2)
        a = air_velocity_ned(roll, pitch, heading, 20.0, alpha)
        assert _deg(zero_sideslip_heading(*a, roll, pitch) - heading) == pytest.approx(0.0, abs=1e-7)


def test_the_plain_direction_is_off_by_about_atan_tan_roll_sin_pitch():
    # a level 45° turn at α = 8°: pitch = α·cosΦ keeps the velocity horizontal
    roll, alpha = math.radians(45.0), math.radians(8.0)
    pitch = math.asin(math.sin(alpha) * math.cos(roll))
    a = air_velocity_ned(roll, pitch, 0.3, 20.0, alpha)
    assert abs(a[2]) < 1e-3 * 20.0
    plain = _deg(math.atan2(a[1], a[0]) - 0.3)
    assert plain == pytest.approx(-math.degrees(math.atan(math.tan(roll) * math.sin(pitch))), abs=0.2)
    assert abs(plain) > 5.0
    assert zero_sideslip_heading(*a, None, None) == pytest.approx(math.atan2(a[1], a[0]))


def test_slope_per_roll_matches_a_finite_difference():
    roll, pitch = math.radians(40.0), math.radians(7.0)
    h = 1e-6
    # level flight (a_D = 0): the correction atan(tanΦ sinΘ) is what the slope differentiates
    f = lambda r: zero_sideslip_heading(20.0, 0.0, 0.0, r, pitch)  # noqa: E731
    assert heading_slope_per_roll(roll, pitch) == pytest.approx(abs(f(roll + h) - f(roll - h)) / (2 * h),
                                                                rel=1e-5)


def _banked_inputs(heading, wind=(0.0, 0.0)):
    roll, alpha = math.radians(40.0), math.radians(7.0)
    pitch = math.asin(math.sin(alpha) * math.cos(roll))
    a = air_velocity_ned(roll, pitch, heading, 25.0, alpha)
    vel = (a[0] + wind[0], a[1] + wind[1])
    return Inputs(now=0.0, gps_vel_ne=vel, gps_vel_d=float(a[2]), wind_ne=wind, roll=roll, pitch=pitch,
                  gps_speed=math.hypot(*vel), gps_course=math.atan2(vel[1], vel[0]))


def test_gnss_velocity_headings_in_a_banked_turn():
    x = _banked_inputs(1.1, wind=(4.0, -3.0))
    assert _deg(HeadingGpsWind(CFG).compute(x)[0] - 1.1) == pytest.approx(0.0, abs=1e-6)
    assert abs(_deg(HeadingGpsWind(OFF).compute(x)[0] - 1.1)) > 3.0  # the paper's atan2
    still = _banked_inputs(1.1)  # no wind: the course is the air velocity's direction
    assert _deg(HeadingGpsCourse(CFG).compute(still)[0] - 1.1) == pytest.approx(0.0, abs=1e-6)
    assert abs(_deg(HeadingGpsCourse(OFF).compute(still)[0] - 1.1)) > 3.0


def _half_circle(cfg, seconds=40.0, rate_hz=10.0, wind=(3.0, -2.0)):
    """A 40° banked 180° turn at α = 7° with the AHRS attitude given, no airspeed."""
    learner = WindLearner(cfg)
    roll, alpha = math.radians(40.0), math.radians(7.0)
    pitch = math.asin(math.sin(alpha) * math.cos(roll))
    for k in range(int(seconds * rate_hz)):
        t = k / rate_hz
        psi = 0.2 + math.pi * t / seconds
        a = air_velocity_ned(roll, pitch, psi, 25.0, alpha)
        learner.update(Inputs(now=t, gps_vel_ne=(a[0] + wind[0], a[1] + wind[1]), gps_vel_d=float(a[2]),
                              ahrs_heading=psi, ahrs_roll=roll, ahrs_pitch=pitch))
    return learner, wind


def test_wind_learned_without_airspeed_in_a_banked_turn():
    learner, wind = _half_circle(CFG)
    assert math.hypot(learner.wind_ne[0] - wind[0], learner.wind_ne[1] - wind[1]) < 0.05
    old, _ = _half_circle(OFF)  # along the heading: the off-nose air velocity reads as wind
    assert math.hypot(old.wind_ne[0] - wind[0], old.wind_ne[1] - wind[1]) > 1.0
