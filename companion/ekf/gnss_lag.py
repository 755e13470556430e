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

with one rotation ``C_n^r`` that is constant up to the drift of the gyro-bias error
(a b_gz error of 0.5°/s, seen on the real 10 Hz log, turns r by 30° a minute: one
rotation for a whole minute of pairs is wrong, and then the best lag is too). So the
fit is made over short windows (the pairs of the last ``WINDOW_S``, where the drift
is a fraction of a degree): for a candidate lag L the specific force is integrated
over the interval shifted by L, the best rotation for the window's pairs is Wahba's
problem, and its residual

    J_win(L) = Σ_win (‖f_k(L)‖² + ‖w_k‖²)/σ_k² − 2·(s₁ + s₂ + d·s₃)              (2)

(s_i the singular values of B(L) = Σ_win f_k(L) w_kᵀ/σ_k², d = sign det(U Vᵀ):
Markley's SVD solution) depends on L and not at all on the filter's attitude, so
the estimate cannot chase the yaw error it is meant to remove. J(L) sums J_win over
the windows with forgetting over ``gnss_lag_memory_s``; σ_k² is the horizontal
noise of w_k (``Increment.cov_ned``). L is the parabolic minimum of J over a grid
of candidate lags, used only once the grid's spread max J − min J exceeds
``gnss_lag_min_information`` (a χ²-like margin: in straight, steady flight every
lag fits equally and L stays at ``gnss_delay_s``).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Deque, Optional, Sequence

import numpy as np


class GnssLagEstimator:
    """Picks the GNSS-velocity latency that best aligns velocity increments with the
    integrated specific force, eq. (2), over a grid of candidate lags."""

    #: the windows of eq. (2): pairs of the last this many seconds, at least MIN_PAIRS
    WINDOW_S = 2.0
    MIN_PAIRS = 4

    def __init__(self, lags: Sequence[float], memory_s: float, min_information: float) -> None:
        self.lags = np.asarray(lags, float)
        self.memory_s = memory_s
        self.min_information = min_information
        self.reset()

    def reset(self) -> None:
        self._window: Deque[tuple] = deque()
        self._cost = np.zeros(self.lags.size)
        self.lag_s: Optional[float] = None
        self.information = 0.0

    def update(self, time_s: float, f_by_lag: np.ndarray, w: Sequence[float], variance: float,
               dt: float) -> None:
        """One GNSS interval ending at ``time_s``: ``f_by_lag`` (n × 3) the mean raw-frame
        specific force for each candidate lag, ``w`` its w^n, ``variance`` its noise."""
        if not (variance > 0.0 and dt > 0.0 and np.all(np.isfinite(f_by_lag))):
            return
        win = self._window
        win.append((time_s, np.asarray(f_by_lag, float), np.asarray(w, float), 1.0 / variance))
        while time_s - win[0][0] > self.WINDOW_S:
            win.popleft()
        if len(win) < self.MIN_PAIRS:
            return
        f = np.stack([e[1] for e in win], axis=1)           # lags × pairs × 3
        ws = np.stack([e[2] for e in win])                  # pairs × 3
        k = np.array([e[3] for e in win])
        b = np.einsum("p,lpi,pj->lij", k, f, ws)
        s = np.einsum("p,lpi,lpi->l", k, f, f) + float(k @ np.sum(ws * ws, axis=1))
        cost = np.empty(self.lags.size)
        for i in range(self.lags.size):
            u, sv, vt = np.linalg.svd(b[i])
            d = 1.0 if np.linalg.det(u @ vt) > 0.0 else -1.0
            cost[i] = s[i] - 2.0 * (sv[0] + sv[1] + d * sv[2])
        self._cost = math.exp(-dt / self.memory_s) * self._cost + cost
        self.information = float(self._cost.max() - self._cost.min())
        if self.information >= self.min_information:
            self.lag_s = self._parabolic_minimum(self._cost)

    def _parabolic_minimum(self, cost: np.ndarray) -> float:
        return parabolic_minimum(self.lags, cost)


def parabolic_minimum(lags: np.ndarray, cost: np.ndarray) -> float:
    """The minimum of ``cost`` over the grid ``lags``, refined by a parabola through
    its neighbours (the grid's edge value when it sits at an edge)."""
    i = int(np.argmin(cost))
    if 0 < i < cost.size - 1:
        c0, c1, c2 = cost[i - 1], cost[i], cost[i + 1]
        den = c0 - 2.0 * c1 + c2
        if den > 0.0:
            step = lags[i + 1] - lags[i]
            return float(lags[i] + 0.5 * step * (c0 - c2) / den)
    return float(lags[i])
