"""§2.1 — pitch from the longitudinal specific force, corrected by dTAS/dt (eq. 6).

    Θ_E = arcsin((a_X − dV_T/dt) / g)                                    (eq. 6)

In body FRD the accelerometer's x reading is ``f_x = u̇ + q·w − r·v + g·sinΘ``; in
quasi-steady flight (small body rates) the ``q·w − r·v`` terms vanish and
``u̇ ≈ dV_T/dt``, which is eq. 6. The estimate is dropped when |ω| says the flight is
not quasi-steady, when the arcsin argument leaves [−1, 1], or below the minimum TAS.
When §2.2 has an angle of attack, the ``q·w`` term (w = V_T·sinα) is removed from
f_x first — a derived refinement of eq. 6 that matters in turns.
dV_T/dt comes from a local regression over the TAS samples (signals.WindowDerivative).
"""

from __future__ import annotations

import math

from ..channels import Channel
from .base import Estimator, rss


class PitchAccel(Estimator):
    name = "pitch_accel"
    channel = Channel("pitch_accel", "rad",
                      "pitch from longitudinal specific force and dTAS/dt (paper 000 §2.1, eq. 6)",
                      "pitch", "e_p_acc")
    sensors = ("imu", "accel", "airspeed")
    signals = ("specific_force_x", "tas", "dtas_dt", "gyro (steadiness check, optional)")

    def compute(self, x):
        c = self.config
        if x.specific_force is None:
            return self.missing("no accelerometer")
        if x.tas is None or x.tas_rate is None:
            return self.missing("no TAS / dTAS/dt")
        if x.tas < c.min_tas_m_s:
            return self.missing("TAS below minimum")
        if x.gyro is not None:
            p, q, r = x.gyro
            if p * p + q * q + r * r > c.max_body_rate_rad_s ** 2:
                return self.missing("not quasi-steady (body rate)")
        dv, dv_se = x.tas_rate
        fx = x.specific_force[0]
        if x.gyro is not None and x.alpha is not None:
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
