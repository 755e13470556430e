"""One home for the physics and the small numerics every layer shares.

Plain-float math (these run for every sample): constants, angle wrapping, the ISA
troposphere, the tilt-compensated magnetic heading and the windowed least-squares
fits behind the estimators' derivatives. SI units and radians throughout.

Missing data: the ISA helpers return ``None`` when their input is missing or
implausible (``None``, NaN, p <= 1000 Pa, T outside 150-350 K) — never a made-up
value. A caller that needs a fallback chooses it where it is used, e.g.
``rho = air_density_kg_m3(p, T); rho = RHO0 if rho is None else rho``.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence, Tuple

import numpy as np

TWO_PI = 2.0 * math.pi
G0 = 9.80665  # m/s², standard gravity
RHO0 = 1.225  # kg/m³, ISA sea-level density
P0 = 101325.0  # Pa, ISA sea-level pressure
T0 = 288.15  # K, ISA sea-level temperature
LAPSE_K_M = 0.0065  # K/m, ISA troposphere lapse rate
R_AIR = 287.053  # J/(kg K), specific gas constant of dry air
ISA_EXPONENT = 0.190263  # R·L/g of the troposphere pressure-altitude law


_isfinite, _remainder, _PI = math.isfinite, math.remainder, math.pi


def finite(x) -> bool:
    """True for a real, finite number (not None, not NaN/inf)."""
    if x.__class__ is float:  # the common case first: a third of the time (issue 15)
        return _isfinite(x)
    return x is not None and isinstance(x, (int, float)) and _isfinite(x)


def wrap_pi(angle: float) -> float:
    """Angle in (-π, π] (IEEE remainder: exact, so small angles come back unchanged)."""
    a = _remainder(angle, TWO_PI)
    return a + TWO_PI if a <= -_PI else a


def wrap_2pi(angle: float) -> float:
    """Heading-like angle in [0, 2π)."""
    a = math.fmod(angle, TWO_PI)
    if a < 0.0:
        a += TWO_PI
    return 0.0 if a >= TWO_PI else a


def pressure_altitude_m(static_pressure_pa: Optional[float]) -> Optional[float]:
    """ISA troposphere pressure altitude, h = T0/L · (1 − (p/p0)^(R·L/g)); None if p is missing."""
    if not finite(static_pressure_pa) or static_pressure_pa <= 1000.0:
        return None
    return (T0 / LAPSE_K_M) * (1.0 - (static_pressure_pa / P0) ** ISA_EXPONENT)


def static_pressure_pa(altitude_m: Optional[float]) -> Optional[float]:
    """The inverse of :func:`pressure_altitude_m`, p = p0 · (1 − L·h/T0)^(g/(R·L));
    None if h is missing or beyond the law (1 − L·h/T0 ≤ 0)."""
    if not finite(altitude_m):
        return None
    base = 1.0 - LAPSE_K_M * altitude_m / T0
    return P0 * base ** (1.0 / ISA_EXPONENT) if base > 0.0 else None


def air_density_kg_m3(static_pressure_pa: Optional[float],
                      temperature_k: Optional[float]) -> Optional[float]:
    """Air density ρ = p / (R T) (ideal gas); None if p or T is missing or implausible."""
    if not (finite(static_pressure_pa) and finite(temperature_k)):
        return None
    if static_pressure_pa <= 1000.0 or not 150.0 < temperature_k < 350.0:
        return None
    return static_pressure_pa / (R_AIR * temperature_k)


def tilt_compensated_heading(field_body: Tuple[float, float, float], roll: float,
                             pitch: float) -> Optional[float]:
    """Magnetic heading in [0, 2π) from a body-FRD field, levelled with roll/pitch.

    The field is rotated into the local-level frame (undoing Φ then Θ); heading is
    ``atan2(-B_y_level, B_x_level)`` (nose east ⇒ north field on the body's −y).
    None when the levelled field has no horizontal part.
    """
    mx, my, mz = field_body
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    hx = mx * cp + (my * sr + mz * cr) * sp
    hy = my * cr - mz * sr
    if hx * hx + hy * hy < 1e-12:
        return None
    return wrap_2pi(math.atan2(-hy, hx))


def tilt_compensated_headings(samples, roll: float, pitch: float):
    """``[(t, heading)]`` of ``(t, field_body)`` samples levelled with one roll/pitch:
    :func:`tilt_compensated_heading` of each (the same operations, so the same numbers),
    the trigonometry once for the batch (the compass samples between two epochs share
    their levelling attitude). Samples whose levelled field has no horizontal part are
    left out (where the single form returns None)."""
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    atan2, fmod = math.atan2, math.fmod
    out = []
    for t, (mx, my, mz) in samples:
        hx = mx * cp + (my * sr + mz * cr) * sp
        hy = my * cr - mz * sr
        if hx * hx + hy * hy < 1e-12:
            continue
        a = fmod(atan2(-hy, hx), TWO_PI)  # wrap_2pi, written out
        if a < 0.0:
            a += TWO_PI
        out.append((t, 0.0 if a >= TWO_PI else a))
    return out


# --- windowed least squares -------------------------------------------------------
#: windows at least this long are fitted with numpy (below, the loop is cheaper)
_NUMPY_MIN_N = 40


def fit_line(ts: Sequence[float], ys: Sequence[float]) -> Optional[Tuple[float, float]]:
    """Least-squares line through ``(ts, ys)``: ``(slope, standard error)`` or None.

    Times and values are taken relative to the newest sample (conditioning); None when
    the times do not spread (a degenerate fit).
    """
    t_ref, y_ref = ts[-1], ys[-1]
    n = len(ts)
    if n >= _NUMPY_MIN_N:
        return _fit_line_np(ts, ys, n, t_ref, y_ref)
    st = sy = stt = sty = 0.0
    for t, y in zip(ts, ys):
        t -= t_ref
        y -= y_ref
        st += t
        sy += y
        stt += t * t
        sty += t * y
    sxx = stt - st * st / n
    if sxx <= 1e-12:
        return None
    slope = (sty - st * sy / n) / sxx
    icpt = (sy - slope * st) / n
    sse = 0.0
    for t, y in zip(ts, ys):
        e = (y - y_ref) - icpt - slope * (t - t_ref)
        sse += e * e
    stderr = math.sqrt(sse / max(n - 2, 1) / sxx)
    return slope, stderr


def _fit_line_np(ts, ys, n, t_ref, y_ref):
    # the same fit as the loop in fit_line (sums in numpy's order: rounding-level
    # differences only); on a 250 Hz window the Python loop dominated the replay
    t = np.array(ts) - t_ref
    y = np.array(ys) - y_ref
    st, sy = float(t.sum()), float(y.sum())
    sxx = float(t @ t) - st * st / n
    if sxx <= 1e-12:
        return None
    slope = (float(t @ y) - st * sy / n) / sxx
    icpt = (sy - slope * st) / n
    e = y - icpt - slope * t
    stderr = math.sqrt(float(e @ e) / max(n - 2, 1) / sxx)
    return slope, stderr


def fit_parabola(ts: Sequence[float], ys: Sequence[float]) -> Optional[Tuple[float, float]]:
    """Least-squares parabola through ``(ts, ys)``: ``(slope at the newest sample,
    its standard error)`` or None when the normal equations are singular."""
    return parabola_slope(parabola_basis(ts), ys)


def parabola_basis(ts: Sequence[float]):
    """The part of :func:`fit_parabola` that depends on the times alone (the sums of
    tᵏ, the cofactors of the normal equations), reusable for every signal sampled at
    the same times: ``parabola_slope(parabola_basis(ts), ys) == fit_parabola(ts, ys)``
    (the same operations in the same order). None when the equations are singular."""
    t_ref = ts[-1]
    n = len(ts)
    if n >= _NUMPY_MIN_N:
        # the sums of the loop below, vectorised: the rows 1, t, t² (V) and their Gram
        # matrix V·Vᵀ in one product (sums in BLAS order: rounding-level differences)
        t = np.array(ts) - t_ref
        v = np.empty((3, n))
        v[0] = 1.0
        v[1] = t
        np.multiply(t, t, out=v[2])
        (_, s1, s2), (_, _, s3), (_, _, s4) = (v @ v.T).tolist()
        rel = v
    else:
        s1 = s2 = s3 = s4 = 0.0
        rel = []
        for t in ts:
            t -= t_ref
            t2 = t * t
            s1 += t
            s2 += t2
            s3 += t2 * t
            s4 += t2 * t2
            rel.append((t, t2))
    # Normal equations [[n,s1,s2],[s1,s2,s3],[s2,s3,s4]] c = b; derivative at
    # t_ref is c1. Inverse by cofactors (symmetric 3×3).
    a, b, c, d, e, f = float(n), s1, s2, s2, s3, s4  # [[a,b,c],[b,d,e],[c,e,f]]
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    det = a * c00 + b * c01 + c * c02
    if abs(det) <= 1e-12 * max(1.0, abs(a * d * f)):
        return None
    c11 = a * f - c * c
    c12 = b * c - a * e
    c22 = a * d - b * b
    return n, rel, c00, c01, c02, c11, c12, c22, 1.0 / det


def parabola_slope(basis, ys: Sequence[float]) -> Optional[Tuple[float, float]]:
    """:func:`fit_parabola` of ``ys`` on the times of ``basis`` (:func:`parabola_basis`)."""
    if basis is None:
        return None
    n, rel, c00, c01, c02, c11, c12, c22, inv = basis
    y_ref = ys[-1]
    if n >= _NUMPY_MIN_N:
        y = np.array(ys) - y_ref
        b0, b1, b2 = (rel @ y).tolist()  # Vy: the three sums in one product
    else:
        b0 = b1 = b2 = 0.0
        for (t, t2), y in zip(rel, ys):
            y -= y_ref
            b0 += y
            b1 += t * y
            b2 += t2 * y
    k0 = (c00 * b0 + c01 * b1 + c02 * b2) * inv
    k1 = (c01 * b0 + c11 * b1 + c12 * b2) * inv
    k2 = (c02 * b0 + c12 * b1 + c22 * b2) * inv
    if n >= _NUMPY_MIN_N:
        r = y - np.array((k0, k1, k2)) @ rel  # y − (k0 + k1·t + k2·t²)
        sse = float(r @ r)
    else:
        sse = 0.0
        for (t, _), y in zip(rel, ys):
            r = (y - y_ref) - k0 - k1 * t - k2 * t * t
            sse += r * r
    var = sse / max(n - 3, 1)
    return k1, math.sqrt(max(var * c11 * inv, 0.0))
