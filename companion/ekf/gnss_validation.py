"""GNSS position validation (thesis ch. 5 §2.1.2.4, eq. 27-28).

A quadratic polynomial fitted (least squares) to the last 2 s of accepted GNSS
positions predicts the position at the new fix's time; the fix is discarded when

    ‖dev‖ = ‖latest - predicted‖ > threshold_GNSS            (eq. 27-28)

Rejected fixes do not enter the history. With fewer than ``min_points`` accepted
fixes in the window (start-up, after an outage or a genuine jump that outlives the
window) nothing can be predicted and the fix is accepted: the validator recovers by
itself instead of locking out a receiver whose position really moved.
"""

from __future__ import annotations

import math
from typing import Optional, Tuple

import numpy as np

from .config import EkfConfig
from .row_deque import RowDeque

#: det(VᵀV) against the product of its diagonal (1 for orthogonal columns) below which
#: the fit falls back to lstsq
MIN_GRAM_RATIO = 1e-9


class GnssValidator:
    """Rejects GNSS fixes that jump away from a polynomial fit of the recent track."""

    def __init__(self, config: EkfConfig = EkfConfig()) -> None:
        self.window_s = config.gnss_validation_window_s
        self.threshold_m = config.gnss_validation_threshold_m
        self.min_points = config.gnss_validation_min_points
        self._history = RowDeque(4)  # rows (t, north, east, down)
        self.rejected = 0
        self.accepted = 0
        self.last_deviation_m: Optional[float] = None

    def reset(self) -> None:
        self._history.clear()
        self.last_deviation_m = None

    def predict(self, time_s: float) -> Optional[np.ndarray]:
        """Quadratic-fit prediction of the NED position at ``time_s`` (or None)."""
        self._prune(time_s)
        if len(self._history) < self.min_points:
            return None
        data = self._history.array
        t = data[:, 0] - time_s
        if t[-1] - t[0] < 0.5 * self.window_s:
            return None
        vander = np.empty((t.size, 3))  # [1, t, t²], filled in place
        vander[:, 0] = 1.0
        vander[:, 1] = t
        np.multiply(t, t, out=vander[:, 2])
        # the normal equations (3×3; t spans ≤ window_s around 0): lstsq's solution to
        # rounding, in three numpy calls instead of its ~15, while the times are spread;
        # times in two tight bursts make VᵀV near singular (review20c: a 6 m error at
        # 0.1 µs bursts, LinAlgError at 1 ns), and lstsq's SVD is used there
        vt = vander.T
        gram = vt @ vander
        if abs(np.linalg.det(gram)) > MIN_GRAM_RATIO * gram[0, 0] * gram[1, 1] * gram[2, 2]:
            return np.linalg.solve(gram, vt @ data[:, 1:])[0]  # the fit at t = time_s
        return np.linalg.lstsq(vander, data[:, 1:], rcond=None)[0][0]

    def check(self, time_s: float, ned: Tuple[float, float, float]) -> bool:
        """True if the fix is accepted (and then remembered)."""
        predicted = self.predict(time_s)
        if predicted is not None:
            d = np.subtract(ned, predicted)
            deviation = math.sqrt(d.dot(d))  # eq. (27), np.linalg.norm's own arithmetic
            self.last_deviation_m = deviation
            if deviation > self.threshold_m:  # eq. (28)
                self.rejected += 1
                return False
        else:
            self.last_deviation_m = None
        if self._history and time_s <= self._history.last():
            return True  # duplicate time: accept, but do not distort the fit
        self._history.append((time_s, ned[0], ned[1], ned[2]))
        self.accepted += 1
        return True

    def _prune(self, time_s: float) -> None:
        while self._history and time_s - self._history.first() > self.window_s:
            self._history.popleft()
        while self._history and self._history.last() > time_s:
            self._history.pop()  # time went back (reset): drop the future
