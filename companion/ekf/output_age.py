"""How old the EKF's attitude may be and still be reported: it follows the IMU.

``[ekf] max_output_age_s`` (0.5 s) alone is the IMU interval itself at 2 Hz, so
at every epoch that falls between two 2 Hz IMU samples (any other stream's, or
the slot clock's) the EKF cell was empty and a worse provider took the output
(bench_robust ``rates_imu2_gps1_att1``: virtual roll 14° with the EKF alone at
3.9°). The attitude is carried to the epoch by the gyro
(``DelayedAttitudeEstimator.attitude_at``), and the filter integrates any
interval up to ``max_dt_s`` in full, so an attitude ``k`` measured IMU
intervals old is what the next IMU sample will start from, not a stale value.

    limit = max(max_output_age_s, min(max_dt_s, k · median(last intervals)))

``k`` = ``max_output_age_intervals`` (1.5: the next sample is late by half an
interval before the cell empties). At 3.3 Hz and faster the fixed limit is the
larger one, so 10-250 Hz IMUs are unchanged; the median (of the last
``WINDOW`` intervals) does not follow one dropout.
"""

from __future__ import annotations

import math
from collections import deque


class OutputAgeLimit:
    """The EKF output-age limit, from the measured primary-IMU interval (see module doc)."""

    WINDOW = 15

    __slots__ = ("fixed_s", "intervals", "ceiling_s", "_gaps", "_last_t", "limit_s", "_long")

    def __init__(self, fixed_s: float, intervals: float, ceiling_s: float) -> None:
        self.fixed_s = float(fixed_s)
        self.intervals = float(intervals)
        self.ceiling_s = float(ceiling_s)
        self._gaps: deque = deque(maxlen=self.WINDOW)
        self._last_t = None
        self.limit_s = self.fixed_s
        #: gaps in the window with intervals·gap > fixed_s (none: the limit is fixed_s)
        self._long = 0

    @classmethod
    def from_config(cls, config) -> "OutputAgeLimit":
        return cls(config.max_output_age_s, config.max_output_age_intervals, config.max_dt_s)

    def on_imu(self, t: float) -> None:
        """One accepted primary-IMU sample at its own time ``t`` (s)."""
        last, self._last_t = self._last_t, t
        if last is None or not (0.0 < t - last <= self.ceiling_s):
            return  # first sample, out of order, or a gap the filter re-initialises on
        gap = t - last
        gaps = self._gaps
        if len(gaps) == self.WINDOW and self.intervals * gaps[0] > self.fixed_s:
            self._long -= 1  # leaves the window with this append
        gaps.append(gap)
        long_gap = self.intervals * gap > self.fixed_s
        if long_gap:
            self._long += 1
        if self.intervals <= 0.0:
            return
        if not self._long:
            # every gap ≤ fixed_s/intervals, so is the median: the fixed limit holds
            # (the common case above 3.3 Hz, without sorting the window per sample)
            self.limit_s = self.fixed_s
            return
        gaps = sorted(gaps)
        n = len(gaps)
        median = gaps[n // 2] if n % 2 else 0.5 * (gaps[n // 2 - 1] + gaps[n // 2])
        by_interval = min(self.intervals * median, self.ceiling_s)
        # the configured fixed limit always holds (also one above max_dt_s); only the
        # interval-based extension is capped by max_dt_s
        self.limit_s = max(self.fixed_s, by_interval) if math.isfinite(by_interval) else self.fixed_s
