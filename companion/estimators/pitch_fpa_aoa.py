"""§2.2 — pitch = flight-path angle + angle of attack (eq. 7–10).

    Θ_E = γ_E + α_E                                                       (eq. 7)
    γ_E = arcsin((dH_B/dt) / V_T)                                         (eq. 8)
    α_E = B · a_z / (g · V_I² · cos γ_E)                                  (eq. 9)
    B   = Θ · V_I²   (learned in flight while Θ is measured correctly)     (eq. 10)

Derived, physically consistent forms used here (and tested):

* Eq. 10 as printed learns B from the *pitch*, which only agrees with eq. 9 when
  γ = 0 and a_z = g. We invert eq. 9 itself: with the trusted (AHRS) pitch,
  α_meas = Θ − γ_E is the angle of attack, and B follows from
  α = B·x with x = a_z/(g V_I² cos γ). ``a_z`` is the "vertical" (up-positive,
  load-factor) acceleration, i.e. −f_z of the FRD accelerometer (≈ g in level flight).
* B is averaged by a recursive least-squares filter with exponential forgetting
  (time constant ``fpa_aoa_memory_s``), updated only while the AHRS pitch is
  fresh and healthy, frozen otherwise (paper: "averaged with a recursive filter").
  With ``fpa_aoa_offset`` an AoA offset α0 (zero-lift angle, wing incidence) is
  learned too: α = α0 + B·x — a real airframe's α is not zero at zero lift.
* Eq. 7 holds wings level. Banked, the body x axis is tilted by α about the banked
  body y axis, so Θ ≈ γ + α·cosΦ; the frontend's roll is used when known.
* A measured angle of attack (AOA_SSA) replaces eq. 9 when present.
"""

from __future__ import annotations

import math

from ..channels import Channel
from .base import Estimator, rss


class PitchFpaAoa(Estimator):
    """Pitch as flight-path angle plus learned angle of attack (Kosacki & Tomczyk §2.2, eqs. 7-10)."""

    name = "pitch_fpa_aoa"
    channel = Channel("pitch_fpa_aoa", "rad",
                      "pitch = flight-path angle (baro dH/dt, TAS) + learned AoA (Kosacki & Tomczyk §2.2, eq. 7-10)",
                      "pitch", "e_p_fpa")
    sensors = ("baro", "airspeed", "imu", "accel")
    signals = ("dH_dt (baro)", "tas", "ias", "specific_force_z", "ahrs_pitch (learning)")

    R_ALPHA = math.radians(0.5) ** 2  # variance of one AHRS-derived AoA sample

    def __init__(self, config):
        super().__init__(config)
        self.n_params = 2 if config.fpa_aoa_offset else 1
        self.reset_learning()
        self._last_t = None

    def reset_learning(self):
        n = self.n_params
        self.theta = [0.0] * n  # [α0, B] or [B]
        # Prior: B free (σ 100 rad·m²/s²), α0 near 0 (σ 3°) — in straight flight only
        # α0 + B·x is identifiable, and this keeps the split on B as in the paper.
        prior = [0.05 ** 2, 1e4] if n == 2 else [1e4]
        self.P = [[prior[i] if i == j else 0.0 for j in range(n)] for i in range(n)]
        self.alpha = None  # last AoA estimate (rad), lent to §2.1's q·w correction
        self.learn_time_s = 0.0
        self.resid_var = 0.03 ** 2  # prior AoA model error (rad²)

    @property
    def B(self):
        return self.theta[-1]

    def _regressor(self, a_z, v_i, gamma, g):
        x = a_z / (g * v_i * v_i * math.cos(gamma))  # eq. 9 without B
        return [1.0, x] if self.n_params == 2 else [x]

    def _learn(self, phi_vec, alpha_meas, dt):
        # Recursive least squares with forgetting λ = exp(−dt/T) (time-based), in
        # Kalman form with the measurement variance R of the AHRS-derived α.
        lam = math.exp(-dt / self.config.fpa_aoa_memory_s)
        P, th = self.P, self.theta
        n = self.n_params
        if n == 2:  # the sums below written out (0 + a + b is a + b: the same numbers)
            (p00, p01), (p10, p11) = P
            f0, f1 = phi_vec
            Pphi = [p00 * f0 + p01 * f1, p10 * f0 + p11 * f1]
            denom = self.R_ALPHA + (f0 * Pphi[0] + f1 * Pphi[1])
            err = alpha_meas - (f0 * th[0] + f1 * th[1])
        else:
            Pphi = [sum(P[i][j] * phi_vec[j] for j in range(n)) for i in range(n)]
            denom = self.R_ALPHA + sum(phi_vec[i] * Pphi[i] for i in range(n))
            err = alpha_meas - sum(phi_vec[i] * th[i] for i in range(n))
        K = [v / denom for v in Pphi]
        for i in range(n):
            th[i] += K[i] * err
        for i in range(n):
            for j in range(n):
                P[i][j] = (P[i][j] - K[i] * Pphi[j]) / lam
        a = min(1.0, dt / 10.0)
        self.resid_var += a * (err * err - self.resid_var)
        self.learn_time_s += dt

    def compute(self, x):
        c = self.config
        self.alpha = None
        dt = 0.0 if self._last_t is None else min(max(x.now - self._last_t, 0.0), 0.2)
        self._last_t = x.now
        if x.climb_rate is None:
            return self.missing("no baro dH/dt")
        if x.tas is None or x.tas < c.min_tas_m_s:
            return self.missing("no TAS or TAS below minimum")
        h_dot, h_se = x.climb_rate
        arg = h_dot / x.tas
        if abs(arg) > 1.0:
            return self.missing("|arcsin argument| > 1 (eq. 8)")
        gamma = math.asin(arg)  # eq. 8
        sigma_gamma = h_se / (x.tas * max(math.cos(gamma), 0.1))
        cos_phi = math.cos(x.roll) if x.roll is not None else 1.0
        if x.aoa is not None:
            alpha, sigma_alpha = x.aoa, 0.02
        else:
            if x.specific_force is None:
                return self.missing("no accelerometer for a_z (eq. 9)")
            v_i = x.ias if x.ias is not None else x.tas
            a_z = -x.specific_force[2]  # up-positive vertical (load) acceleration
            phi_vec = self._regressor(a_z, v_i, gamma, x.g)
            if (x.ahrs_pitch is not None and dt > 0.0 and cos_phi > 0.5):
                alpha_meas = (x.ahrs_pitch - gamma) / cos_phi  # eq. 7 inverted
                self._learn(phi_vec, alpha_meas, dt)  # eq. 10, derived form
            if self.learn_time_s < c.fpa_aoa_min_learn_s:
                return self.missing("B not learned yet (needs a trusted pitch first)")
            alpha = sum(p * t for p, t in zip(phi_vec, self.theta))  # eq. 9
            sigma_alpha = math.sqrt(self.resid_var)
        self.alpha = alpha
        pitch = gamma + alpha * cos_phi  # eq. 7 (banked form)
        return pitch, rss(sigma_gamma, sigma_alpha, c.model_sigma_rad)
