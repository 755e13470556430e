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
from .base import Estimator, rss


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
        return phi, rss(math.cos(phi) ** 2 * k * rss(rate_se, level), c.model_sigma_rad)
