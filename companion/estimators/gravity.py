"""Companions: roll and pitch from the gravity direction in steady flight.

Not in Kosacki & Tomczyk; the classic accelerometer levelling a user expects as a last
resort. In unaccelerated flight the specific force is −g expressed in body axes:
f = (g sinΘ, −g sinΦ cosΘ, −g cosΦ cosΘ), so

    Φ = atan2(−f_y, −f_z),   Θ = atan2(f_x, √(f_y² + f_z²)).

In a coordinated turn the specific force stays on the body z axis and these read
zero bank, so they are given only when |f| is within ``gravity_max_accel_dev`` of g
*and* the gyro shows no turning (|ω| below ``gravity_max_rate``); without a usable
gyro the steadiness cannot be checked and there is no estimate.
"""

from __future__ import annotations

import math

from ..channels import Channel
from .base import Estimator, rss


def _steady(x, c):
    if x.specific_force is None:
        return "no accelerometer"
    if x.gyro is None:
        return "no gyro to check steadiness"
    fx, fy, fz = x.specific_force
    if abs(math.sqrt(fx * fx + fy * fy + fz * fz) - x.g) > c.gravity_max_accel_dev_m_s2:
        return "accelerated flight (|f| != g)"
    p, q, r = x.gyro
    if p * p + q * q + r * r > c.gravity_max_rate_rad_s ** 2:
        return "rotating (turn or manoeuvre)"
    return None


def _gravity_sigma(x, c) -> float:
    """Angle uncertainty of the gravity direction: accelerometer noise and the
    largest acceleration the steadiness test lets through, both over g."""
    return rss(c.accel_noise_m_s2 / x.g, c.gravity_max_accel_dev_m_s2 / x.g, c.model_sigma_rad)


def turn_bank(x) -> float:
    """The bank a coordinated turn at this epoch's turn rate needs, atan(V·χ̇/g)
    (Kosacki & Tomczyk §2.4, eq. 13): its centripetal acceleration lies along the body z
    axis with gravity, so the gravity roll reads wings level by this much. The rate
    gate alone lets it through: at 50 m/s, 0.06 rad/s is a 17° turn (a JSBSim
    pattern flight: EKF 16°, roll_gravity 0.4° in a 15° turn). V·χ̇ from GNSS speed and
    course rate; without them the gyro's turn rate √(q² + r²) with TAS or GNSS speed."""
    speed = x.gps_speed
    if speed is not None and x.course_rate is not None and math.isfinite(x.course_rate[0]):
        return math.atan(abs(speed * x.course_rate[0]) / x.g)
    speed = x.tas if x.tas is not None else speed
    if speed is None or x.gyro is None:
        return 0.0
    _, q, r = x.gyro
    return math.atan(speed * math.sqrt(q * q + r * r) / x.g)


class RollGravity(Estimator):
    """Roll from the gravity direction in steady unaccelerated flight (accelerometer levelling)."""

    name = "roll_gravity"
    channel = Channel("roll_gravity", "rad",
                      "roll from the gravity direction, steady unaccelerated flight only (companion, not Kosacki & Tomczyk)",
                      "roll", "e_r_grav")
    sensors = ("imu", "accel", "gyro")
    signals = ("specific_force", "gyro (steadiness)")

    def compute(self, x):
        why = _steady(x, self.config)
        if why:
            return self.missing(why)
        fx, fy, fz = x.specific_force
        sigma = rss(_gravity_sigma(x, self.config), turn_bank(x))
        return math.atan2(-fy, -fz), sigma


class PitchGravity(Estimator):
    """Pitch from the gravity direction in steady unaccelerated flight (accelerometer levelling)."""

    name = "pitch_gravity"
    channel = Channel("pitch_gravity", "rad",
                      "pitch from the gravity direction, steady unaccelerated flight only (companion, not Kosacki & Tomczyk)",
                      "pitch", "e_p_grav")
    sensors = ("imu", "accel", "gyro")
    signals = ("specific_force", "gyro (steadiness)")

    def compute(self, x):
        why = _steady(x, self.config)
        if why:
            return self.missing(why)
        fx, fy, fz = x.specific_force
        sigma = _gravity_sigma(x, self.config)
        return math.atan2(fx, math.sqrt(fy * fy + fz * fz)), sigma
