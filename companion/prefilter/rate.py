"""IMU sample-rate estimation from timestamps (robust to jitter, gaps are resets)."""

from __future__ import annotations

from collections import deque
from typing import Optional

import numpy as np


class RateEstimator:
    """Mean of the last ``window`` sample intervals within 25 % of their median.

    ``push(t)`` classifies each timestamp: ``"ok"``, ``"first"``, ``"duplicate"``
    (same time), ``"backwards"`` or ``"gap"`` (longer than ``gap_periods`` median
    periods, or than ``max_gap_s`` before the rate is known). Only "ok" intervals
    enter the median, so one gap or one late sample never moves the rate.
    """

    def __init__(self, window: int = 32, gap_periods: float = 5.0, min_intervals: int = 8,
                 max_gap_s: float = 0.5):
        self.window = max(3, int(window))
        self.gap_periods = float(gap_periods)
        self.min_intervals = max(1, min(int(min_intervals), self.window))
        self.max_gap_s = float(max_gap_s)
        self._dts: deque = deque(maxlen=self.window)
        self._last: Optional[float] = None
        self._median: Optional[float] = None
        self._pushes = 0

    def push(self, time_s: float) -> str:
        last, self._last = self._last, time_s
        if last is None:
            return "first"
        dt = time_s - last
        if dt == 0.0:
            self._last = last
            return "duplicate"
        if dt < 0.0:
            return "backwards"
        limit = self.gap_periods * self._median if self._median else self.max_gap_s
        if dt > limit:
            return "gap"
        self._dts.append(dt)
        self._pushes += 1
        # the rate moves slowly: refresh the estimate every 16 intervals (cheap per sample)
        if len(self._dts) >= self.min_intervals and (self._median is None or self._pushes % 16 == 0):
            d = np.asarray(self._dts)
            med = float(np.median(d))
            near = d[np.abs(d - med) <= 0.25 * med]  # trimmed mean: precise, outlier-proof
            self._median = float(near.mean()) if len(near) else med
        return "ok"

    @property
    def period_s(self) -> Optional[float]:
        return self._median

    @property
    def rate_hz(self) -> Optional[float]:
        return 1.0 / self._median if self._median else None
