"""Kalman measurement updates in fewer matrix products (issue 15, tolerance identity).

Every update of the attitude and position filters is the Joseph form, valid for any
gain (the masked gains of ``AttitudeEkf._masked_update`` are suboptimal):

    P⁺ = (I − K H) P (I − K H)ᵀ + K R Kᵀ

With ``B = P Hᵀ`` (n×m) and ``S = H P Hᵀ + R`` (m×m, m ≤ 3 ≪ n) and P symmetric
(``H P = Bᵀ``) it expands, exactly, to

    P⁺ = P − K Bᵀ − B Kᵀ + K S Kᵀ = P + E + Eᵀ,   E = K (½ S Kᵀ − Bᵀ)

three small products instead of five n×n ones and an n×n identity: the same matrix
up to rounding (reassociated: ``tests/test_ekf_kalman_forms.py`` compares both on
random states). Written as ``E + Eᵀ`` the correction is exactly symmetric, and P is
symmetrised first: the prediction ``F P Fᵀ`` leaves a rounding asymmetry that the
five-product form washed out and ``P + E + Eᵀ`` would keep and accumulate (review20c:
max|P − Pᵀ|/max|P| of the position filter 4e-16 → 2e-9 over a 30-minute flight without
it, 0 with it). (The
shorter ``P + (K S − B) Kᵀ − K Bᵀ`` is not: it reads ``H P`` as ``Bᵀ``, so a rounding
asymmetry of P grows by ``K H (P − Pᵀ)`` per update; it diverged within minutes on
the simulated 2.5 Hz flight.) For the optimal gain ``K = B S⁻¹`` this is the
textbook ``P − K H P``.
``S⁻¹`` of a 1×1 is ``1/S`` (the correctly rounded inverse, as LAPACK's).
Also the closed-form largest eigenvalue of a 2×2 covariance block (the wind's σ).
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np


def inverse(S: np.ndarray) -> np.ndarray:
    """``S⁻¹`` of an innovation covariance (1×1: the division)."""
    return 1.0 / S if S.shape[0] == 1 else np.linalg.inv(S)


def nis(P: np.ndarray, H: np.ndarray, y: np.ndarray, R: np.ndarray) -> float:
    """Normalised innovation squared yᵀ (H P Hᵀ + R)⁻¹ y (the χ² gates)."""
    return float((y.T @ np.linalg.solve(H @ P @ H.T + R, y))[0, 0])


def joseph_update(x: np.ndarray, P: np.ndarray, B: np.ndarray, S: np.ndarray, SI: np.ndarray,
                  y: np.ndarray, mask: Optional[np.ndarray] = None):
    """``(x⁺, P⁺)`` of the update with innovation ``y`` (m×1), ``B = P Hᵀ``,
    ``S = H P Hᵀ + R`` and ``SI = S⁻¹``; ``mask`` (n×1 of 0/1) zeroes the gain outside
    some states."""
    K = B @ SI
    if mask is not None:
        K = K * mask
    x = x + K @ y
    E = K @ (0.5 * (S @ K.T) - B.T)
    return x, 0.5 * (P + P.T) + (E + E.T)


def largest_eigenvalue_2x2(P, i: int = 0) -> float:
    """Largest eigenvalue of the symmetric 2×2 block ``P[i:i+2, i:i+2]`` (its lower
    triangle, as ``np.linalg.eigvalsh``): ``(a + d)/2 + hypot((a − d)/2, b)``."""
    a, d, b = float(P[i, i]), float(P[i + 1, i + 1]), float(P[i + 1, i])
    return 0.5 * (a + d) + math.hypot(0.5 * (a - d), b)
