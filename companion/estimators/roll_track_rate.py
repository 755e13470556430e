"""§2.4 — roll from the GPS track-angle rate and ground speed (eq. 13).

    Φ_E = arctg((dΨ_G/dt) · V_GS / g)                                   (eq. 13)

In a steady coordinated turn the lift's horizontal part, g·tanΦ, is perpendicular
to the *air* velocity; the part of the inertial acceleration perpendicular to the
ground velocity is V_GS·dΨ_G/dt. So eq. 13 is exact in calm air and, in a steady
wind, reads tanΦ·cos(crab) = V_GS·(dΨ_G/dt)/g with crab = Ψ_G − (direction of the
air velocity). Derived correction applied here when a learned wind is known:
the crab angle follows from v_GPS − U, and eq. 13 is divided by cos(crab)
(1.3 % of tanΦ at 9° of crab — 0.3° of roll in a 24° turn). dΨ_G/dt is a local
regression over the unwrapped GPS course (signals.WindowDerivative); below the
minimum ground speed the course is meaningless and there is no estimate. The
steady-turn assumption is checked with the gyro roll rate when the gyro is usable.
"""

from __future__ import annotations

import math

from ..channels import Channel
from .base import Estimator, rss, turn_model_sigma


class RollTrackRate(Estimator):
    """Roll from the GPS track-angle rate and ground speed (Kosacki & Tomczyk §2.4, eq. 13)."""

    name = "roll_track_rate"
    channel = Channel("roll_track_rate", "rad",
                      "roll from GPS track-angle rate and ground speed (Kosacki & Tomczyk §2.4, eq. 13)",
                      "roll", "e_r_trk")
    sensors = ("gps",)
    signals = ("gps course rate", "gps ground speed", "gyro p (steadiness check, optional)")

    def compute(self, x):
        c = self.config
        if x.course_rate is None or x.gps_speed is None:
            return self.missing("no GPS track rate")
        if x.gps_speed < c.min_groundspeed_m_s:
            return self.missing("ground speed below minimum")
        if x.gyro is not None and abs(x.gyro[0]) > c.max_roll_rate_rad_s:
            return self.missing("not a steady turn (roll rate)")
        rate, rate_se = x.course_rate
        k = x.gps_speed / x.g
        if x.wind_ne is not None and x.gps_vel_ne is not None:
            vn, ve = x.gps_vel_ne
            an, ae = vn - x.wind_ne[0], ve - x.wind_ne[1]
            va = math.hypot(an, ae)
            if va > c.min_tas_m_s and x.gps_speed > 0.0:
                cos_crab = (vn * an + ve * ae) / (va * x.gps_speed)
                if cos_crab > 0.5:
                    k /= cos_crab
        phi = math.atan(rate * k)  # eq. 13
        return phi, rss(math.cos(phi) ** 2 * k * rate_se, c.model_sigma_rad, turn_model_sigma(x, phi))
