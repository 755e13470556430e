"""Shared signal helpers for the analytical-redundancy estimators (Kosacki & Tomczyk §2).

Plain-float math only: these run for every sample and every output epoch.

* :class:`WindowDerivative` — dTAS/dt, dH/dt and dΨ/dt by local polynomial
  regression over a time window using the samples' own timestamps (jittered,
  duplicated or quantised samples are fine; the paper names the derivatives of noisy,
  quantised signals as its main error source, so no two-point differences here);
* Euler-rate propagation (eq. 1).

Angles, the ISA atmosphere, the tilt-compensated heading and the least-squares fits
themselves live in :mod:`companion.physics` (paper §2.6's "function that will
standardize the angle" is :func:`companion.physics.wrap_pi`).
"""

from __future__ import annotations

import math
from array import array

from typing import Optional, Tuple

from ..physics import finite, fit_line, fit_parabola, parabola_basis, parabola_slope, wrap_pi

_isfinite = math.isfinite


class SharedTimes:
    """The time-only part of a parabola fit (:func:`~companion.physics.parabola_basis`),
    shared by the windows of signals sampled at the same times (TAS and baro altitude
    from one air-data message; GNSS course and velocity): computed once per window
    content, reused while another window holds the same times (compared as floats)."""

    __slots__ = ("ts", "basis")

    def __init__(self):
        self.ts = None
        self.basis = None

    def basis_of(self, ts: array):
        """The basis of the times ``ts`` (an ``array("d")``)."""
        if self.ts is None or self.ts != ts:
            self.ts = array("d", ts)
            self.basis = parabola_basis(ts)
        return self.basis


class WindowDerivative:
    """Derivative of a sampled signal by a local polynomial fit over ``window_s``.

    ``order`` 1: least-squares line over the window; its slope is the derivative at
    the window's centroid (a lag of about ``window_s/2``), very robust to noise.
    ``order`` 2: least-squares parabola, derivative evaluated at the newest sample
    (no lag, about 4× noisier). Both use the real sample timestamps, so jitter and
    irregular rates are handled (a Savitzky-Golay filter on non-uniform time).

    ``shared``: a :class:`SharedTimes` of the windows sampled at the same times (order
    2), whose fits then share their time part (the same results).

    ``angle=True`` unwraps the samples (dΨ/dt across 359°→0°). A gap longer than
    ``max_gap_s`` or time going backwards resets the window (a long gap is a reset).
    :meth:`rate` returns ``(derivative, standard_error)`` or ``None``.
    """

    __slots__ = ("window_s", "order", "min_samples", "max_gap_s", "angle", "_t", "_y",
                 "_last_raw", "_fit", "rejected", "shared")

    def __init__(self, window_s: float = 1.0, order: int = 1, min_samples: int = 4,
                 max_gap_s: float = 1.5, angle: bool = False,
                 shared: Optional[SharedTimes] = None):
        if order not in (1, 2):
            raise ValueError("order must be 1 or 2")
        self.window_s = float(window_s)
        self.order = order
        self.min_samples = max(min_samples, order + 2)
        self.max_gap_s = float(max_gap_s)
        self.angle = angle
        # flat float arrays, not deques: numpy takes them through the buffer protocol
        # (a 100-sample window: ~1 µs instead of ~7 µs per np.array), the loop fits
        # iterate them as floats; the same values either way, so the same fits
        self._t = array("d")
        self._y = array("d")
        self._last_raw: Optional[float] = None
        self._fit = None
        self.rejected = 0  # non-finite or out-of-order samples (counted, not fatal)
        #: order 2: the parabola's time part, shared with windows of the same times
        self.shared = shared

    def reset(self) -> None:
        del self._t[:]
        del self._y[:]
        self._last_raw = None
        self._fit = None

    def add(self, t: float, y: float) -> None:
        if not ((t.__class__ is float and y.__class__ is float and _isfinite(t) and _isfinite(y))
                or (finite(t) and finite(y))):  # (the float case without two calls)
            self.rejected += 1
            return
        ts = self._t
        if ts:
            last_t = ts[-1]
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
        ys = self._y
        ts.append(t)
        ys.append(value)
        cutoff = t - self.window_s - 1e-9
        if ts[0] < cutoff:
            k = 1
            while ts[k] < cutoff:  # (the newest sample is t > cutoff: k stays in range)
                k += 1
            del ts[:k]
            del ys[:k]
        self._fit = None

    def extend(self, pairs) -> None:
        """:meth:`add` of each ``(t, y)`` in turn (the same windows, resets, unwrapping
        and counts), the window trimmed once at the end: trimming drops only the oldest
        samples and the next add reads only the newest, so once gives the same window."""
        ts, ys = self._t, self._y
        added = False
        for t, y in pairs:
            if not ((t.__class__ is float and y.__class__ is float and _isfinite(t)
                     and _isfinite(y)) or (finite(t) and finite(y))):
                self.rejected += 1
                continue
            if ts:
                last_t = ts[-1]
                if t <= last_t:
                    if t < last_t - self.max_gap_s:
                        self.reset()
                    else:
                        self.rejected += 1
                        continue
                elif t - last_t > self.max_gap_s:
                    self.reset()
            if self.angle:
                value = y if self._last_raw is None or not ys else ys[-1] + wrap_pi(y - self._last_raw)
                self._last_raw = y
            else:
                value = y
            ts.append(t)
            ys.append(value)
            added = True
        if not added:
            return
        cutoff = ts[-1] - self.window_s - 1e-9
        if ts[0] < cutoff:
            k = 1
            while ts[k] < cutoff:
                k += 1
            del ts[:k]
            del ys[:k]
        self._fit = None

    @property
    def last_time(self) -> Optional[float]:
        return self._t[-1] if self._t else None

    @property
    def eval_time(self) -> Optional[float]:
        """The time the derivative of :meth:`rate` belongs to: the window's centroid
        (order 1: a line's slope is the derivative there) or the newest sample (order
        2). ``now − eval_time`` is the rate's lag, which costs ``ψ̈·lag`` while the
        rate changes (at 2 Hz over 1.5 s: ≈ 0.75 s + the newest sample's age)."""
        ts = self._t
        if not ts:
            return None
        return sum(ts) / len(ts) if self.order == 1 else ts[-1]

    def rate(self, now: float, max_age_s: float = 1.0) -> Optional[Tuple[float, float]]:
        """(derivative, standard error), or ``None`` if the window is too thin/old."""
        if not self._t or now - self._t[-1] > max_age_s:
            return None
        n = len(self._t)
        if n < self.min_samples or self._t[-1] - self._t[0] < 0.5 * self.window_s:
            return None
        if self._fit is None:
            if self.order == 1:
                self._fit = fit_line(self._t, self._y)
            elif self.shared is not None:  # = fit_parabola(self._t, self._y)
                self._fit = parabola_slope(self.shared.basis_of(self._t), self._y)
            else:
                self._fit = fit_parabola(self._t, self._y)
        return self._fit


def euler_rates(roll: float, pitch: float, p: float, q: float, r: float):
    """Euler-angle rates from body rates, Kosacki & Tomczyk eq. (1)."""
    sr, cr = math.sin(roll), math.cos(roll)
    cp = math.cos(pitch)
    if abs(cp) < 1e-3:
        cp = math.copysign(1e-3, cp)
    tp = math.sin(pitch) / cp
    qr = q * sr + r * cr
    return p + qr * tp, q * cr - r * sr, qr / cp
