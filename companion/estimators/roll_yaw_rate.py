"""§2.3 — roll from the yaw rate and speed in a steady turn (eq. 11–12).

    Φ_E = arctg(r_Z · V / g)                                             (eq. 11)
    r_Z = r · cosΘ · cosΦ_E   (as printed)                                (eq. 12)

Eq. 12 as printed is not the Earth-vertical turn rate: in a steady coordinated
level turn at turn rate ψ̇ the body rates are (eq. 2 with Φ̇ = Θ̇ = 0)
p = −ψ̇ sinΘ, q = ψ̇ sinΦ cosΘ, r = ψ̇ cosΦ cosΘ, so the printed r_Z equals
ψ̇·cos²Φ·cos²Θ — 25 % low at 30° of bank. The physically correct r_Z is the
Euler yaw rate of eq. 1,

    r_Z = ψ̇ = (q·sinΦ + r·cosΦ) / cosΘ                                  (eq. 1, 3rd row)

which is exact in that turn (and reduces to r/(cosΘ cosΦ) with q from the same
turn). Because Φ appears on both sides, tanΦ = V·ψ̇(Φ)/g is solved by a fixed-point
iteration; its map is flat at the solution (ψ̇(Φ') ∝ cos(Φ−Φ')), so it converges in a
few steps. Θ is the frontend's best pitch (0 if none).

Speed: the turn relation holds for the velocity whose direction the yaw rate turns,
the air-relative velocity (coordinated flight, steady wind), so V = TAS when the
airspeed is usable; otherwise the paper's ground speed V_GS (exact only in calm air).
"""

from __future__ import annotations

import math

from ..channels import Channel
from .base import Estimator, rss, turn_model_sigma


class RollYawRate(Estimator):
    """Roll from the body yaw/pitch rates and speed in a steady turn (Kosacki & Tomczyk §2.3, eqs. 11-12)."""

    name = "roll_yaw_rate"
    channel = Channel("roll_yaw_rate", "rad",
                      "roll from body yaw/pitch rates and speed in a steady turn (Kosacki & Tomczyk §2.3, eq. 11-12 corrected)",
                      "roll", "e_r_yaw")
    sensors = ("imu", "gyro")
    signals = ("gyro q, r", "tas (else gps ground speed)", "pitch (frontend)")

    iterations = 6

    def compute(self, x):
        c = self.config
        if x.gyro is None:
            return self.missing("no gyro")
        if (c.roll_yaw_rate_speed == "tas_then_gps" and x.tas is not None
                and x.tas >= c.min_tas_m_s):
            v = x.tas
        elif x.gps_speed is not None and x.gps_speed >= c.min_groundspeed_m_s:
            v = x.gps_speed
        else:
            return self.missing("no speed above minimum")
        p, q, r = x.gyro
        if abs(p) > c.max_roll_rate_rad_s:
            return self.missing("not a steady turn (roll rate)")
        cos_t = math.cos(x.pitch) if x.pitch is not None else 1.0
        if cos_t < 0.2:
            return self.missing("pitch too steep")
        k = v / (x.g * cos_t)
        phi = math.atan(k * r)  # first guess: r ≈ ψ̇
        for _ in range(self.iterations):
            phi = math.atan(k * (q * math.sin(phi) + r * math.cos(phi)))  # eq. 11 + eq. 1
        # dΦ = cos²Φ · (V/g) dψ̇, with dψ̇ ≈ gyro noise / cosΘ
        sigma = rss(math.cos(phi) ** 2 * k * c.gyro_noise_rad_s, c.model_sigma_rad,
                    turn_model_sigma(x, phi))
        return phi, sigma
