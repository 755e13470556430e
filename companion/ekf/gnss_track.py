"""The last second of GNSS ground velocity: its speed and track rates (kinematics.py).

The kinematic compensation of the accelerometer (``centripetal_compensation``) takes
the tangential acceleration dV/dt and the ground track's turn rate dχ/dt from the
GNSS fixes over the last ~1 s. They change only when a fix arrives, but are asked
for at every IMU sample, so they are computed once per fix (issue 15).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Optional, Tuple

from .rotations import wrap_pi


class GnssTrackHistory:
    """GNSS (time, speed, course, horizontal speed) over the last second."""

    WINDOW_S = 1.0

    def __init__(self, timeout_s: float, min_speed_m_s: float) -> None:
        self.timeout_s = timeout_s
        self.min_speed_m_s = min_speed_m_s
        self._fixes: deque = deque()
        self._cache: tuple = (None, (0.0, None))

    def add(self, time_s: float, v3) -> None:
        """A fix's NED velocity (v_D 0 when unknown) at ``time_s``; time going back clears."""
        hist = self._fixes
        if hist and time_s <= hist[-1][0]:
            hist.clear()
        hist.append((time_s, math.sqrt(v3[0] ** 2 + v3[1] ** 2 + v3[2] ** 2),
                     math.atan2(v3[1], v3[0]), math.hypot(v3[0], v3[1])))
        while time_s - hist[0][0] > self.WINDOW_S:
            hist.popleft()

    def rates(self, t: float) -> Tuple[float, Optional[float]]:
        """(dV/dt of the speed, dχ/dt of the track in rad/s) at ``t``: (0, None) without
        a fix in the last ``timeout_s`` or over less than 0.5 s; χ̇ None below
        ``min_speed_m_s`` (no course)."""
        hist = self._fixes
        if len(hist) < 2 or t - hist[-1][0] > self.timeout_s:
            return 0.0, None
        cached = self._cache
        if cached[0] is hist[-1]:
            return cached[1]
        t0, v0, c0, h0 = hist[0]
        t1, v1, c1, h1 = hist[-1]
        span = t1 - t0
        if span < 0.5:
            rates = (0.0, None)
        elif min(h0, h1) < self.min_speed_m_s:
            rates = ((v1 - v0) / span, None)
        else:
            rates = ((v1 - v0) / span, wrap_pi(c1 - c0) / span)
        self._cache = (hist[-1], rates)
        return rates
