"""Eq. (2) of :mod:`.gnss_gravity` and its Jacobian over the three angles, on floats.

``h(Θ) = C_n^b(Θ)·w^n`` (``C_b^n`` of thesis eq. 14, transposed) and ``∂h/∂Θ`` by
central differences (±1e-6 rad). Why a module: the update runs at every GNSS fix and
the seven direction cosine matrices (the state and ±step in each angle) share most
of their sines and cosines; each is computed once here, with the same expressions as
:func:`.rotations.dcm_body_to_ned`, so H, h and C are the same doubles as seven
calls of it (``tests/test_ekf_fast_forms.py`` compares the two). The filter now takes
the closed-form Jacobian (:func:`gravity_h_jacobian_analytic`, issue 15's tolerance
identity); the differences stay as its reference (``tests/test_ekf_kalman_forms.py``).
"""

from __future__ import annotations

import math
from typing import Sequence, Tuple

#: central-difference step of the Jacobian, rad
STEP = 1e-6

Vec3 = Tuple[float, float, float]


def _dcm(cr: float, sr: float, cp: float, sp: float, cy: float, sy: float):
    """``rotations.dcm_body_to_ned`` from its sines and cosines (the same expressions)."""
    return ((cp * cy, -cr * sy + sr * sp * cy, sr * sy + cr * sp * cy),
            (cp * sy, cr * cy + sr * sp * sy, -sr * cy + cr * sp * sy),
            (-sp, sr * cp, cr * cp))


def gravity_h(c, w_ned: Sequence[float]) -> Vec3:
    """``C_n^b·w^n`` for ``c`` = C_b^n as rows (``sum()`` kept: the same doubles as
    before on every Python, whose float ``sum`` may compensate)."""
    (c00, c01, c02), (c10, c11, c12), (c20, c21, c22) = c
    w0, w1, w2 = w_ned
    return (sum((c00 * w0, c10 * w1, c20 * w2)), sum((c01 * w0, c11 * w1, c21 * w2)),
            sum((c02 * w0, c12 * w1, c22 * w2)))


def gravity_h_jacobian(roll: float, pitch: float, yaw: float, w_ned: Sequence[float]):
    """(C_b^n at Θ, h(Θ), the three columns ∂h/∂φ, ∂h/∂θ, ∂h/∂ψ)."""
    angles = (roll, pitch, yaw)
    trig = [(math.cos(a), math.sin(a)) for a in angles]
    c = _dcm(*trig[0], *trig[1], *trig[2])
    columns = []
    for j in range(3):
        plus, minus = list(trig), list(trig)
        a = angles[j]
        ap, am = a + STEP, a - STEP
        plus[j] = (math.cos(ap), math.sin(ap))
        minus[j] = (math.cos(am), math.sin(am))
        hp = gravity_h(_dcm(*plus[0], *plus[1], *plus[2]), w_ned)
        hm = gravity_h(_dcm(*minus[0], *minus[1], *minus[2]), w_ned)
        columns.append(((hp[0] - hm[0]) / 2e-6, (hp[1] - hm[1]) / 2e-6, (hp[2] - hm[2]) / 2e-6))
    return c, gravity_h(c, w_ned), columns


def gravity_h_jacobian_analytic(roll: float, pitch: float, yaw: float, w_ned: Sequence[float]):
    """:func:`gravity_h_jacobian` with the exact derivatives instead of central
    differences (issue 15: one DCM's trig instead of seven; the columns differ from the
    differences by their truncation and rounding, ~1e-9 of ‖w‖). With ``C_n^b =
    R_x(φ)ᵀ R_y(θ)ᵀ R_z(ψ)ᵀ``: ``u = R_z(ψ)ᵀ w``, ``v = R_y(θ)ᵀ u``, ``h = R_x(φ)ᵀ v``, so
    ``∂h/∂φ = (0, h_z, −h_y)``, ``∂h/∂θ = R_x(φ)ᵀ ∂v/∂θ`` and ``∂h/∂ψ = R_x(φ)ᵀ R_y(θ)ᵀ (u_y, −u_x, 0)``.
    ``h`` itself is :func:`gravity_h` of the DCM (the same doubles as before)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    c = _dcm(cr, sr, cp, sp, cy, sy)
    h = gravity_h(c, w_ned)
    w0, w1, w2 = w_ned
    u0, u1 = cy * w0 + sy * w1, cy * w1 - sy * w0
    v1, v2 = u1, sp * u0 + cp * w2
    d0, d2 = -sp * u0 - cp * w2, cp * u0 - sp * w2  # ∂v/∂θ (its y part is 0)
    col_roll = (0.0, -sr * v1 + cr * v2, -cr * v1 - sr * v2)
    col_pitch = (d0, sr * d2, cr * d2)
    col_yaw = (cp * u1, -cr * u0 + sr * sp * u1, sr * u0 + cr * sp * u1)
    return c, h, [col_roll, col_pitch, col_yaw]
