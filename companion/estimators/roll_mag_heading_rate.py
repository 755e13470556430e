"""§2.5 — roll from the magnetic-heading rate and TAS (eq. 14).

    Φ_E = arctg((dΨ_M/dt) · V_T / g)                                     (eq. 14)

Ψ_M is the magnetometer heading, tilt-compensated with the frontend's best roll and
pitch at the time of each magnetometer sample (the previous epoch's virtual
attitude, so the chain works with the AHRS gone); dΨ_M/dt is a local regression
over the unwrapped heading. The heading rate of coordinated flight turns the
air-relative velocity, so TAS is the right speed here (cf. §2.3).
"""

from __future__ import annotations

import math

from ..channels import Channel
from .base import Estimator, lag_sigma, rss


class RollMagHeadingRate(Estimator):
    """Roll from the magnetic-heading rate and TAS (Kosacki & Tomczyk §2.5, eq. 14)."""

    name = "roll_mag_heading_rate"
    channel = Channel("roll_mag_heading_rate", "rad",
                      "roll from tilt-compensated magnetic heading rate and TAS (Kosacki & Tomczyk §2.5, eq. 14)",
                      "roll", "e_r_mag")
    sensors = ("mag", "airspeed")
    signals = ("mag heading rate", "tas", "roll/pitch (frontend, tilt compensation)")

    def compute(self, x):
        c = self.config
        if x.mag_heading_rate is None:
            return self.missing("no magnetic heading rate")
        if x.tas is None or x.tas < c.min_tas_m_s:
            return self.missing("no TAS above minimum")
        if x.gyro is not None and abs(x.gyro[0]) > c.max_roll_rate_rad_s:
            return self.missing("not a steady turn (roll rate)")
        rate, rate_se = x.mag_heading_rate
        k = x.tas / x.g
        phi = math.atan(rate * k)  # eq. 14
        # a levelling-attitude error δΦ tilts the heading by ≈ tan(I)·δΦ; changing
        # over the derivative window it becomes a heading-rate error
        level = 2.0 * x.tan_inclination * x.level_sigma / c.mag_rate_window_s
        return phi, rss(math.cos(phi) ** 2 * k * rss(rate_se, level), c.model_sigma_rad,
                        lag_sigma(x, x.mag_heading_rate_lag_s, c.max_roll_rate_rad_s), self._beyond_gyro(x, rate, k, phi))

    @staticmethod
    def _beyond_gyro(x, rate: float, k: float, phi: float) -> float:
        """The roll error a compass heading rate faster than the gyro's turn rate
        shows, rad. The turn rate's body components are q = ψ̇·sinΦ·cosΘ,
        r = ψ̇·cosΦ·cosΘ (eq. 2, steady turn), so |ψ̇| ≤ √(q² + r²)/cosΘ in any
        attitude; a compass chain levelled with a wrong roll, or uncalibrated, can
        break that by far (bench_robust at a 2 Hz IMU: −2.6 rad/s in a 0.5 rad/s
        turn, a roll of −79° for +45° with σ 1°). Its part beyond the bound is an
        error whose size in roll is the distance to the roll of the bound (atan is
        flat there, so the linearised σ would hide it)."""
        if x.gyro is None:
            return 0.0
        _, q, r = x.gyro
        cos_t = math.cos(x.pitch) if x.pitch is not None else 1.0
        bound = math.hypot(q, r) / max(cos_t, 0.2)
        if abs(rate) <= bound:
            return 0.0
        return abs(phi - math.atan(math.copysign(bound, rate) * k))
