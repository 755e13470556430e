"""§2.4 — roll from the GPS track-angle rate and ground speed (eq. 13).

    Φ_E = arctg((dΨ_G/dt) · V_GS / g)                                   (eq. 13)

In a steady coordinated turn the horizontal inertial acceleration is V_GS·dΨ_G/dt
(velocity over ground turning at the track rate) and the lift's horizontal part
g·tanΦ balances it, so eq. 13 is exact in steady wind too. dΨ_G/dt is a local
regression over the unwrapped GPS course (signals.WindowDerivative); below the
minimum ground speed the course is meaningless and there is no estimate. The
steady-turn assumption is checked with the gyro roll rate when the gyro is usable.
"""

from __future__ import annotations

import math

from ..channels import Channel
from .base import Estimator, rss


class RollTrackRate(Estimator):
    name = "roll_track_rate"
    channel = Channel("roll_track_rate", "rad",
                      "roll from GPS track-angle rate and ground speed (paper 000 §2.4, eq. 13)",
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
        phi = math.atan(rate * k)  # eq. 13
        return phi, rss(math.cos(phi) ** 2 * k * rate_se, c.model_sigma_rad)
