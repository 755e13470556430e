"""When a stream was last heard from, and how its arrivals are spaced (issues 13/14).

A validator's own sample times say when the data was *measured*; a stream that
arrives late (a GPS 300 ms behind the IMU on another path) or a link that drops
out altogether is silent in a different sense. :class:`ArrivalClock` keeps the
receiver's side: the newest autopilot time known when the stream's last sample
arrived, the gaps between those arrivals (a timeout must follow them too), and a
credit for a gap of the whole link, during which no stream could be heard.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Deque


class ArrivalClock:
    """The receiver's view of one stream: last arrival, arrival gaps, link-gap credit."""

    __slots__ = ("heard_s", "gaps", "changed")

    def __init__(self, depth: int = 41) -> None:
        self.heard_s = -math.inf
        self.gaps: Deque[float] = deque(maxlen=depth)
        #: a new gap since the last :meth:`timeout_floor` (the validator's memo)
        self.changed = False

    def heard(self, arrival_s: float) -> None:
        """A sample arrived when the newest autopilot time received was ``arrival_s``."""
        last = self.heard_s
        if arrival_s > last:
            if last > -math.inf and arrival_s - last < 10.0:  # (10 s: a new start)
                self.gaps.append(arrival_s - last)
                self.changed = True
            self.heard_s = arrival_s

    def credit(self, since_s: float, seconds: float) -> None:
        """A gap of the whole link of ``seconds``: the silence since ``since_s`` is
        counted without it (not an arrival: no gap is recorded)."""
        self.heard_s = max(self.heard_s, since_s) + seconds

    def timeout_floor(self, quantile_factor: float) -> float:
        """The least timeout the arrival gaps allow: ``quantile_factor`` × their
        90th percentile and 1.2 × the longest of the last ones (0 before 3 gaps)."""
        self.changed = False
        if len(self.gaps) < 3:
            return 0.0
        ordered = sorted(self.gaps)
        return max(quantile_factor * ordered[int(0.9 * (len(ordered) - 1))], 1.2 * ordered[-1])
