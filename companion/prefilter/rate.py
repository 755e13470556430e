"""IMU sample-rate estimation from jittered timestamps (gaps are resets).

The thesis (ch. 4 §2, ch. 8 §8.3) assumes a known, constant sample rate: the FIR
banks are designed for it and their delays are exact in samples. A real link's
timestamps are the autopilot's scheduler times (quantised, jittered by a fraction
of the period) or receive times (late by an exponential amount). The median or a
trimmed mean of single intervals follows that jitter: on a 50 Hz stream quantised
to 5 ms with 7 ms jitter the single intervals are 10-30 ms, and their median jumps
between 15, 20 and 25 ms (issue 13: 44-56 Hz, 104 bank redesigns in 300 s).

Here the period is the slope of a straight line through the last ``window``
timestamps against their sample counts (least squares, then once more without the
points whose residual exceeds 4 robust sigmas: late deliveries). Timestamp jitter does not
accumulate — each time is a nominal time plus its own error — so the slope's error
falls as N^-1.5 instead of the single interval's N^0. An interval of at least 2.5
periods counts as ``round(dt / period)`` periods (lost samples). A single lost sample
(an interval of ~2 periods) is not told from an interval that ends on a late sample
under a third-of-a-period jitter; counting either wrongly shifts every later count,
so it counts as one period and biases the slope by ~1/window while it is in the
window (measured: a few %, inside the 10 % re-design tolerance). The estimate is
published once two successive fits (16 samples apart) agree within 2 %.
"""

from __future__ import annotations

from collections import deque
from typing import Optional

import numpy as np


class RateEstimator:
    """Sample period from a robust line fit of time against sample count.

    ``push(t)`` classifies each timestamp: ``"ok"``, ``"first"``, ``"duplicate"``
    (same time), ``"backwards"`` or ``"gap"`` (longer than ``gap_periods`` periods,
    or than ``max_gap_s`` before the rate is known). A gap or a step back restarts
    the fit's run of timestamps (the rate estimate itself is kept), so one gap or
    one late sample never moves the rate.
    """

    #: an interval this many periods long (or more) means samples were lost
    LOSS_PERIODS = 2.5

    def __init__(self, window: int = 64, gap_periods: float = 5.0, min_intervals: int = 32,
                 max_gap_s: float = 1.0, refresh: int = 16):
        self.window = max(4, int(window))
        self.gap_periods = float(gap_periods)
        self.min_intervals = max(3, min(int(min_intervals), self.window - 1))
        self.max_gap_s = float(max_gap_s)
        self.refresh = max(1, int(refresh))
        self._times: deque = deque(maxlen=self.window)  # timestamps of this run
        self._last: Optional[float] = None
        self._period: Optional[float] = None
        self._confirmed = False
        self._pushes = 0
        #: number of estimates computed (each refresh)
        self.estimates = 0

    def push(self, time_s: float) -> str:
        last, self._last = self._last, time_s
        if last is None:
            self._restart(time_s)
            return "first"
        dt = time_s - last
        if dt == 0.0:
            self._last = last
            return "duplicate"
        if dt < 0.0:
            self._restart(time_s)
            return "backwards"
        limit = self.gap_periods * self._period if self._confirmed else self.max_gap_s
        if dt > limit:
            self._restart(time_s)
            return "gap"
        self._times.append(time_s)
        self._pushes += 1
        if len(self._times) > self.min_intervals and (
                self._period is None or self._pushes % self.refresh == 0):
            period = self._fit()
            if period is not None:
                # known once two successive fits agree (an unlucky start with several
                # lost samples would otherwise decide the bank design)
                if self._period is not None and abs(period / self._period - 1.0) <= 0.02:
                    self._confirmed = True
                self._period = period
                self.estimates += 1
        return "ok"

    def _restart(self, time_s: float) -> None:
        self._times.clear()
        self._times.append(time_s)

    def _periods(self, dt: np.ndarray) -> np.ndarray:
        """Periods per interval: 1, or n for an interval of at least LOSS_PERIODS
        periods (n - 1 samples lost). Below that threshold a long interval may just
        end on a late sample, and counting it as two would bias every later count."""
        ref = self._period
        if ref is None:
            return np.ones(len(dt))
        return np.where(dt >= self.LOSS_PERIODS * ref, np.round(dt / ref), 1.0)

    def _fit(self) -> Optional[float]:
        t = np.fromiter(self._times, float, len(self._times))
        t -= t[-1]
        k = np.concatenate(([0.0], np.cumsum(self._periods(np.diff(t)))))
        keep = np.ones(len(t), dtype=bool)
        slope = None
        for _ in range(2):  # least squares, then without the outliers (late deliveries)
            kk = k[keep]
            if len(kk) < 3 or kk.max() - kk.min() <= 0:  # (np.ptp, without its dispatch)
                return None
            slope, icpt = _line_fit(kk, t[keep])
            resid = t - (slope * k + icpt)
            mad = float(_median(np.abs(resid - _median(resid))))
            keep = np.abs(resid) <= max(4.0 * 1.4826 * mad, 1e-9)
        return float(slope) if slope > 0 else None

    @property
    def period_s(self) -> Optional[float]:
        """The estimated period once two successive fits agree within 2 %, else None."""
        return self._period if self._confirmed else None

    @property
    def rate_hz(self) -> Optional[float]:
        return 1.0 / self._period if self._confirmed and self._period else None


# The two helpers below compute exactly what ``np.polyfit(x, y, 1)`` and ``np.median``
# compute, the same operations in the same order (bit for bit: test_prefilter_rate.py),
# without their argument checks and dispatch: the fit runs every 16 IMU samples, and
# those wrappers were most of its cost (issue 15, the live path's ~12 µs per sample).


def _line_fit(x: np.ndarray, y: np.ndarray):
    """(slope, intercept) of ``np.polyfit(x, y, 1)``: least squares on the column-scaled
    Vandermonde matrix [x, 1] (LAPACK gelsd through ``lstsq``), rcond = len(x)·eps."""
    lhs = np.empty((len(x), 2))
    lhs[:, 0] = x
    lhs[:, 1] = 1.0
    scale = np.sqrt((lhs * lhs).sum(axis=0))
    lhs /= scale
    c = np.linalg.lstsq(lhs, y, len(x) * _EPS)[0] / scale
    return c[0], c[1]


def _median(a: np.ndarray):
    """``np.median`` of a 1-D array: the middle element, or the mean of the two middle
    ones, of the sorted values; NaN if any value is NaN (sorted last)."""
    s = np.sort(a)
    n = len(s)
    if s[n - 1] != s[n - 1]:
        return s[n - 1]
    m = n // 2
    return s[m] if n % 2 else (s[m - 1] + s[m]) / 2


_EPS = np.finfo(float).eps
