"""A measurement update of up to three rows on plain floats (issue 15, tolerance identity).

The GNSS-gravity update (``AttitudeEkf.update_gnss_gravity``) and the GNSS position
update (``PositionEkf.update_position``) have a 3×n Jacobian with nonzeros in three
columns only (the angles; the position). On numpy each of their ~25 small-array
operations costs a few microseconds of dispatch in a running pipeline, more than its
arithmetic (measured on the 50 Hz replay: 90 µs per gravity update). Here the same
update is ~500 float operations in list comprehensions, with the Joseph form of
:mod:`.kalman_forms` (``P⁺ = P + E + Eᵀ``, ``E = K (½ S Kᵀ − Bᵀ)``, exactly symmetric)
and the 3×3 inverse by cofactors (the adjugate over the determinant; ``S`` is an
innovation covariance, symmetric positive definite, so it is well conditioned at the
sizes used here). ``tests/test_ekf_kalman_forms.py`` compares it with the numpy form.
"""

from __future__ import annotations

from typing import List, Optional, Sequence

Rows = List[List[float]]


def inv3(S: Sequence[Sequence[float]]) -> Optional[Rows]:
    """Inverse of a 3×3 matrix by cofactors; None when singular."""
    (a, b, c), (d, e, f), (g, h, i) = S
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * A + b * B + c * C
    if not det != 0.0:
        return None
    k = 1.0 / det
    return [[A * k, (c * h - b * i) * k, (b * f - c * e) * k],
            [B * k, (a * i - c * g) * k, (c * d - a * f) * k],
            [C * k, (b * g - a * h) * k, (a * e - b * d) * k]]


def update3(P: Rows, cols: Sequence[int], H: Rows, R: Rows, y: Sequence[float],
            gate_nis: float = 0.0, keep: Optional[Sequence[bool]] = None):
    """Update of an n-state filter with a 3-row measurement whose Jacobian is ``H``
    (3×3) in the state columns ``cols`` and zero elsewhere; ``R`` 3×3, innovation
    ``y`` (3). ``keep[i]`` False zeroes the gain of state i (Joseph form holds).

    Returns ``(dx, P⁺, S, S⁻¹, nis)``; ``dx`` and ``P⁺`` are None when the NIS
    exceeds ``gate_nis`` (> 0) or S is singular."""
    n = len(P)
    c0, c1, c2 = cols
    (h00, h01, h02), (h10, h11, h12), (h20, h21, h22) = H
    # B = P Hᵀ (n×3)
    B = [(p[c0] * h00 + p[c1] * h01 + p[c2] * h02,
          p[c0] * h10 + p[c1] * h11 + p[c2] * h12,
          p[c0] * h20 + p[c1] * h21 + p[c2] * h22) for p in P]
    # S = H B[cols] + R
    Bc = (B[c0], B[c1], B[c2])
    S = [[H[a][0] * Bc[0][b] + H[a][1] * Bc[1][b] + H[a][2] * Bc[2][b] + R[a][b]
          for b in range(3)] for a in range(3)]
    SI = inv3(S)
    if SI is None:
        return None, None, S, None, float("inf")
    y0, y1, y2 = y
    z0 = SI[0][0] * y0 + SI[0][1] * y1 + SI[0][2] * y2
    z1 = SI[1][0] * y0 + SI[1][1] * y1 + SI[1][2] * y2
    z2 = SI[2][0] * y0 + SI[2][1] * y1 + SI[2][2] * y2
    nis = y0 * z0 + y1 * z1 + y2 * z2
    if gate_nis > 0.0 and nis > gate_nis:
        return None, None, S, SI, nis
    (s00, s01, s02), (s10, s11, s12), (s20, s21, s22) = SI
    K = [(b0 * s00 + b1 * s10 + b2 * s20, b0 * s01 + b1 * s11 + b2 * s21,
          b0 * s02 + b1 * s12 + b2 * s22) for b0, b1, b2 in B]
    if keep is not None:
        K = [k if kept else (0.0, 0.0, 0.0) for k, kept in zip(K, keep)]
    dx = [k0 * y0 + k1 * y1 + k2 * y2 for k0, k1, k2 in K]
    # W = ½ S Kᵀ − Bᵀ, stored by state (n×3); E = K W (n×n); P⁺ = P + E + Eᵀ
    (t00, t01, t02), (t10, t11, t12), (t20, t21, t22) = S
    W = [(0.5 * (t00 * k0 + t01 * k1 + t02 * k2) - b[0],
          0.5 * (t10 * k0 + t11 * k1 + t12 * k2) - b[1],
          0.5 * (t20 * k0 + t21 * k1 + t22 * k2) - b[2]) for (k0, k1, k2), b in zip(K, B)]
    E = [[k0 * w0 + k1 * w1 + k2 * w2 for w0, w1, w2 in W] for k0, k1, k2 in K]
    P_new = [[P[i][j] + (E[i][j] + E[j][i]) for j in range(n)] for i in range(n)]
    return dx, P_new, S, SI, nis
