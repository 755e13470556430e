"""The GNSS velocity's latency against the IMU, estimated in flight (issue 13).

A receiver reports a velocity ``L`` seconds after the instant it describes (0.1-0.25 s
is common; ArduPilot's EK3_GPS_DELAY defaults to 220 ms), and a log's time stamp may
or may not have it removed. The GNSS-gravity measurement (:mod:`.gnss_gravity`,
eq. 2) pairs the velocity increment with the specific force integrated over the
same interval, so a wrong ``L`` is an error ``δw ≈ −δL·ẇ``: in a turn ẇ is the
centripetal acceleration turning at ψ̇, so the error lies along ∂h/∂ψ — it looks
exactly like a yaw error (and in a bank, through the unobservable rotation about
w, like a pitch error δψ·tan φ). Measured on the real 10 Hz ALFA log with the
yaw-aiding filter: EKF yaw RMS 11.4 / 5.2 / 2.2 / 8.2° with L = 0 / 0.1 / 0.2 /
0.3 s, while the rebuilt 2.5 Hz ALFA logs are best with L = 0. L must be learned.

Attitude-free criterion. In the gyro's free-running frame r (``q_raw`` of Fig. 8.1)
eq. (1) of :mod:`.gnss_gravity` reads, for every GNSS interval k,

    ΔF^r_k/Δt_k = C_n^r · w^n_k,     w^n_k = Δv_k/Δt_k − g^n                    (1)

with one constant (slowly drifting) rotation ``C_n^r``. For a candidate lag L the
specific force is integrated over the interval shifted by L; the best rotation for
the pairs is Wahba's problem, and its residual

    J(L) = Σ λ^{age}·(‖f_k(L)‖² + ‖w_k‖²)/σ_k² − 2·(s₁ + s₂ + d·s₃)             (2)

(s_i the singular values of B(L) = Σ λ^{age} f_k(L) w_kᵀ/σ_k², d = sign det(U Vᵀ):
Markley's SVD solution) depends on L and not at all on the filter's attitude, so
the estimate cannot chase the yaw error it is meant to remove. ``λ`` forgets over
``gnss_lag_memory_s``; σ_k² is the horizontal noise of w_k (``Increment.cov_ned``).
L is the parabolic minimum of J over a grid of candidate lags, used only once the
grid's spread max J − min J exceeds ``gnss_lag_min_information`` (a χ²-like
margin: in straight, steady flight every lag fits equally and L stays at
``gnss_delay_s``).
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np


class GnssLagEstimator:
    """Picks the GNSS-velocity latency that best aligns velocity increments with the
    integrated specific force, eq. (2), over a grid of candidate lags."""

    def __init__(self, lags: Sequence[float], memory_s: float, min_information: float) -> None:
        self.lags = np.asarray(lags, float)
        self.memory_s = memory_s
        self.min_information = min_information
        self.reset()

    def reset(self) -> None:
        n = self.lags.size
        self._b = np.zeros((n, 3, 3))
        self._s = np.zeros(n)
        self.lag_s: Optional[float] = None
        self.information = 0.0

    def update(self, f_by_lag: np.ndarray, w: Sequence[float], variance: float, dt: float) -> None:
        """One GNSS interval: ``f_by_lag`` (n × 3) the mean raw-frame specific force for
        each candidate lag, ``w`` the w^n of that interval, ``variance`` its noise."""
        if not (variance > 0.0 and dt > 0.0 and np.all(np.isfinite(f_by_lag))):
            return
        lam = math.exp(-dt / self.memory_s)
        w = np.asarray(w, float)
        self._b = lam * self._b + np.einsum("li,j->lij", f_by_lag, w) / variance
        self._s = lam * self._s + (np.sum(f_by_lag * f_by_lag, axis=1) + float(w @ w)) / variance
        cost = np.empty(self.lags.size)
        for i, b in enumerate(self._b):
            u, s, vt = np.linalg.svd(b)
            d = 1.0 if np.linalg.det(u @ vt) > 0.0 else -1.0
            cost[i] = self._s[i] - 2.0 * (s[0] + s[1] + d * s[2])
        self.information = float(cost.max() - cost.min())
        if self.information < self.min_information:
            return
        self.lag_s = self._parabolic_minimum(cost)

    def _parabolic_minimum(self, cost: np.ndarray) -> float:
        i = int(np.argmin(cost))
        if 0 < i < cost.size - 1:
            c0, c1, c2 = cost[i - 1], cost[i], cost[i + 1]
            den = c0 - 2.0 * c1 + c2
            if den > 0.0:
                step = self.lags[i + 1] - self.lags[i]
                return float(self.lags[i] + 0.5 * step * (c0 - c2) / den)
        return float(self.lags[i])
