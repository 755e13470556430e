"""Shared signal helpers for the analytical-redundancy estimators (paper 000 §2).

Plain-float math only: these run for every sample and every output epoch.

* angle normalisation (paper §2.6: "a function that will standardize the angle");
* :class:`WindowDerivative` — dTAS/dt, dH/dt and dΨ/dt by local polynomial
  regression over a time window using the samples' own timestamps (jittered,
  duplicated or quantised samples are fine; the paper names the derivatives of noisy,
  quantised signals as its main error source, so no two-point differences here);
* air-data helpers (ISA pressure altitude, IAS → TAS);
* tilt-compensated magnetic heading and Euler-rate propagation (eq. 1).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from typing import Optional, Tuple

TWO_PI = 2.0 * math.pi
G0 = 9.80665  # m/s², standard gravity
RHO0 = 1.225  # kg/m³, ISA sea-level density
P0 = 101325.0  # Pa
T0 = 288.15  # K
R_AIR = 287.053  # J/(kg K)


def wrap_pi(angle: float) -> float:
    """Angle in (-π, π]."""
    a = math.fmod(angle + math.pi, TWO_PI)
    if a <= 0.0:
        a += TWO_PI
    return a - math.pi


def wrap_2pi(angle: float) -> float:
    """Heading-like angle in [0, 2π)."""
    a = math.fmod(angle, TWO_PI)
    if a < 0.0:
        a += TWO_PI
    return 0.0 if a >= TWO_PI else a


def finite(x) -> bool:
    return x is not None and isinstance(x, (int, float)) and math.isfinite(x)


class WindowDerivative:
    """Derivative of a sampled signal by a local polynomial fit over ``window_s``.

    ``order`` 1: least-squares line over the window; its slope is the derivative at
    the window's centroid (a lag of about ``window_s/2``), very robust to noise.
    ``order`` 2: least-squares parabola, derivative evaluated at the newest sample
    (no lag, about 4× noisier). Both use the real sample timestamps, so jitter and
    irregular rates are handled (a Savitzky-Golay filter on non-uniform time).

    ``angle=True`` unwraps the samples (dΨ/dt across 359°→0°). A gap longer than
    ``max_gap_s`` or time going backwards resets the window (a long gap is a reset).
    :meth:`rate` returns ``(derivative, standard_error)`` or ``None``.
    """

    __slots__ = ("window_s", "order", "min_samples", "max_gap_s", "angle", "_t", "_y",
                 "_last_raw", "_fit", "rejected")

    def __init__(self, window_s: float = 1.0, order: int = 1, min_samples: int = 4,
                 max_gap_s: float = 1.5, angle: bool = False):
        if order not in (1, 2):
            raise ValueError("order must be 1 or 2")
        self.window_s = float(window_s)
        self.order = order
        self.min_samples = max(min_samples, order + 2)
        self.max_gap_s = float(max_gap_s)
        self.angle = angle
        self._t: deque = deque()
        self._y: deque = deque()
        self._last_raw: Optional[float] = None
        self._fit = None
        self.rejected = 0  # non-finite or out-of-order samples (counted, not fatal)

    def reset(self) -> None:
        self._t.clear()
        self._y.clear()
        self._last_raw = None
        self._fit = None

    def add(self, t: float, y: float) -> None:
        if not (finite(t) and finite(y)):
            self.rejected += 1
            return
        if self._t:
            last_t = self._t[-1]
            if t <= last_t:
                if t < last_t - self.max_gap_s:
                    self.reset()  # time jumped back: a reset, start again
                else:
                    self.rejected += 1  # duplicate / reordered sample: ignore
                    return
            elif t - last_t > self.max_gap_s:
                self.reset()
        if self.angle:
            if self._last_raw is None or not self._y:
                value = y
            else:
                value = self._y[-1] + wrap_pi(y - self._last_raw)
            self._last_raw = y
        else:
            value = y
        self._t.append(t)
        self._y.append(value)
        cutoff = t - self.window_s
        while self._t[0] < cutoff - 1e-9:
            self._t.popleft()
            self._y.popleft()
        self._fit = None

    @property
    def last_time(self) -> Optional[float]:
        return self._t[-1] if self._t else None

    def rate(self, now: float, max_age_s: float = 1.0) -> Optional[Tuple[float, float]]:
        """(derivative, standard error), or ``None`` if the window is too thin/old."""
        if not self._t or now - self._t[-1] > max_age_s:
            return None
        n = len(self._t)
        if n < self.min_samples or self._t[-1] - self._t[0] < 0.5 * self.window_s:
            return None
        if self._fit is None:
            self._fit = self._linear() if self.order == 1 else self._quadratic()
        return self._fit

    def _linear(self):
        ts, ys = self._t, self._y
        t_ref, y_ref = ts[-1], ys[-1]
        n = len(ts)
        if n >= _NUMPY_MIN_N:
            return self._linear_np(n, t_ref, y_ref)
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

    def _linear_np(self, n, t_ref, y_ref):
        # the same fit as the loop in _linear (sums in numpy's order: rounding-level
        # differences only); on a 250 Hz window the Python loop dominated the replay
        t = np.array(self._t) - t_ref
        y = np.array(self._y) - y_ref
        st, sy = float(t.sum()), float(y.sum())
        sxx = float(t @ t) - st * st / n
        if sxx <= 1e-12:
            return None
        slope = (float(t @ y) - st * sy / n) / sxx
        icpt = (sy - slope * st) / n
        e = y - icpt - slope * t
        stderr = math.sqrt(float(e @ e) / max(n - 2, 1) / sxx)
        return slope, stderr

    def _quadratic(self):
        ts, ys = self._t, self._y
        t_ref, y_ref = ts[-1], ys[-1]
        n = len(ts)
        if n >= _NUMPY_MIN_N:
            # the sums of the loop below, vectorised (see _linear_np)
            t = np.array(ts) - t_ref
            y = np.array(ys) - y_ref
            t2 = t * t
            sums = (float(t.sum()), float(t2.sum()), float((t2 * t).sum()),
                    float((t2 * t2).sum()), float(y.sum()), float(t @ y), float(t2 @ y))
            return self._solve_quadratic(n, *sums, t_ref, y_ref, (t, y))
        s1 = s2 = s3 = s4 = 0.0
        b0 = b1 = b2 = 0.0
        for t, y in zip(ts, ys):
            t -= t_ref
            y -= y_ref
            t2 = t * t
            s1 += t
            s2 += t2
            s3 += t2 * t
            s4 += t2 * t2
            b0 += y
            b1 += t * y
            b2 += t2 * y
        return self._solve_quadratic(n, s1, s2, s3, s4, b0, b1, b2, t_ref, y_ref)

    def _solve_quadratic(self, n, s1, s2, s3, s4, b0, b1, b2, t_ref, y_ref, arrays=None):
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
        inv = 1.0 / det
        k0 = (c00 * b0 + c01 * b1 + c02 * b2) * inv
        k1 = (c01 * b0 + c11 * b1 + c12 * b2) * inv
        k2 = (c02 * b0 + c12 * b1 + c22 * b2) * inv
        if arrays is not None:
            t, y = arrays
            r = y - k0 - k1 * t - k2 * t * t
            sse = float(r @ r)
        else:
            sse = 0.0
            for t, y in zip(self._t, self._y):
                t -= t_ref
                r = (y - y_ref) - k0 - k1 * t - k2 * t * t
                sse += r * r
        var = sse / max(n - 3, 1)
        return k1, math.sqrt(max(var * c11 * inv, 0.0))


#: windows at least this long are fitted with numpy (below, the loop is cheaper)
_NUMPY_MIN_N = 40


def pressure_altitude_m(static_pressure_pa: float) -> Optional[float]:
    """ISA pressure altitude (troposphere) from static pressure."""
    if not finite(static_pressure_pa) or static_pressure_pa <= 1000.0:
        return None
    return (T0 / 0.0065) * (1.0 - (static_pressure_pa / P0) ** 0.190263)


def density_kg_m3(static_pressure_pa: Optional[float], temperature_k: Optional[float]):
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
    """
    mx, my, mz = field_body
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    hx = mx * cp + (my * sr + mz * cr) * sp
    hy = my * cr - mz * sr
    if hx * hx + hy * hy < 1e-12:
        return None
    return wrap_2pi(math.atan2(-hy, hx))


def euler_rates(roll: float, pitch: float, p: float, q: float, r: float):
    """Euler-angle rates from body rates, paper 000 eq. (1)."""
    sr, cr = math.sin(roll), math.cos(roll)
    cp = math.cos(pitch)
    if abs(cp) < 1e-3:
        cp = math.copysign(1e-3, cp)
    tp = math.sin(pitch) / cp
    qr = q * sr + r * cr
    return p + qr * tp, q * cr - r * sr, qr / cp
