"""§2.1 — pitch from the longitudinal specific force, corrected by dTAS/dt (eq. 6).

    Θ_E = arcsin((a_X − dV_T/dt) / g)                                    (eq. 6)

In body FRD the accelerometer's x reading is ``f_x = u̇ + q·w − r·v + g·sinΘ``; in
quasi-steady flight (small body rates) the ``q·w − r·v`` terms vanish and
``u̇ ≈ dV_T/dt``, which is eq. 6. The estimate is dropped when |ω| says the flight is
not quasi-steady, when the arcsin argument leaves [−1, 1], or below the minimum TAS.
Derived refinement of dV/dt (config ``pitch_accel_speed_rate``, default
"gps_then_tas"): the accelerometer feels the *inertial* acceleration, while dTAS/dt
also contains the airspeed changes gusts cause (no inertial acceleration at all);
on the real ArduPlane log eq. 6 with dTAS/dt is worse than no correction. So when
the GPS is usable, u̇ is the GPS-velocity derivative projected on the direction of
the air velocity (v_GPS − learned wind; else the AHRS heading; else the GPS
course) — projecting matters in wind: d|v_GPS|/dt alone is g·tanΦ·sin(crab) off in
a turn. Without GPS, the paper's dTAS/dt.

When §2.2 has an angle of attack, the ``q·w`` term (w = V_T·sinα) is removed from
f_x first — a derived refinement of eq. 6 that matters in turns.
dV_T/dt comes from a local regression over the TAS samples (signals.WindowDerivative).
"""

from __future__ import annotations

import math

from ..channels import Channel
from .base import Estimator, rss


class PitchAccel(Estimator):
    """Pitch from the longitudinal specific force corrected by dTAS/dt (Kosacki & Tomczyk §2.1, eq. 6)."""

    name = "pitch_accel"
    channel = Channel("pitch_accel", "rad",
                      "pitch from longitudinal specific force and dTAS/dt (Kosacki & Tomczyk §2.1, eq. 6)",
                      "pitch", "e_p_acc")
    sensors = ("imu", "accel")  # + airspeed or GPS, gated through the inputs
    signals = ("specific_force_x", "tas", "dtas_dt or GPS acceleration",
               "gyro (steadiness check, optional)")

    def _inertial_rate(self, x):
        """u̇ from GPS: horizontal acceleration projected on the air-velocity direction."""
        if x.gps_accel_ne is None or x.gps_vel_ne is None:
            return None
        vn, ve = x.gps_vel_ne
        if x.wind_ne is not None:
            vn, ve = vn - x.wind_ne[0], ve - x.wind_ne[1]
        elif x.ahrs_heading is not None:
            vn, ve = math.cos(x.ahrs_heading), math.sin(x.ahrs_heading)
        norm = math.hypot(vn, ve)
        if norm < 1e-6:
            return None
        an, ae, se = x.gps_accel_ne
        return (an * vn + ae * ve) / norm, se

    def compute(self, x):
        c = self.config
        if x.specific_force is None:
            return self.missing("no accelerometer")
        speed = x.tas if x.tas is not None else x.gps_speed
        if speed is None or speed < (c.min_tas_m_s if x.tas is not None else c.min_groundspeed_m_s):
            return self.missing("no speed above minimum")
        rate = self._inertial_rate(x) if c.pitch_accel_speed_rate == "gps_then_tas" else None
        if rate is None:
            if x.tas is None or x.tas_rate is None:
                return self.missing("no dV/dt (TAS or GPS)")
            rate = x.tas_rate
        if x.gyro is not None:
            p, q, r = x.gyro
            if p * p + q * q + r * r > c.max_body_rate_rad_s ** 2:
                return self.missing("not quasi-steady (body rate)")
        dv, dv_se = rate
        fx = x.specific_force[0]
        if x.gyro is not None and x.alpha is not None and x.tas is not None:
            # derived refinement: remove the q·w term (w = V_T sinα, v ≈ 0 when
            # coordinated) with the AoA of §2.2 — it is 0.5° in a 24° bank turn.
            fx -= x.gyro[1] * x.tas * math.sin(x.alpha)
        arg = (fx - dv) / x.g  # eq. 6
        if abs(arg) > 1.0:
            return self.missing("|arcsin argument| > 1")
        pitch = math.asin(arg)
        sigma = rss(rss(c.accel_noise_m_s2, dv_se) / (x.g * max(math.cos(pitch), 0.1)),
                    c.model_sigma_rad)
        return pitch, sigma
