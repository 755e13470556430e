"""Fusion horizon: measurements held until the delayed filter clock reaches their time.

Thesis ch. 8 (Fig. 8.1, eq. 8.1-8.3) runs the attitude EKF at ``t - τ`` so that the
pre-filtered accelerometer, late by τ, meets the state of its own instant; the
current attitude is the delayed one carried forward by the gyro increment. The
same construction serves a GNSS fix that reaches the filter late — stamped when it
reached the autopilot (``gnss_nav_lag`` moves it back 0.15-0.18 s) or held up by the
link: with ``att_fusion_horizon_s`` = H the delayed clock runs ``max(τ, H)`` behind
the newest IMU sample, and every measurement (GNSS heading, GNSS-gravity interval,
accelerometer) is fused when that clock passes its own time, in time order. A fix
up to H late is then fused exactly as if it had arrived in order: the same
predictions and updates in the same order, the result the same to rounding (up to
the position filter's velocity in the kinematic compensation, which takes fixes on
arrival). EKF3 keeps a fusion time horizon for the same reason.

Without it (H = 0, the default) a late fix is *transported* to the filter's time with
the gyro increment (``late.py``): exact up to the process noise over the interval.
The result still differs from the in-order run because the fix reached the filter
later and the updates of one instant come in another order (heading before GNSS
gravity instead of after). With the course bias as a state and ψ aided by the GNSS
gravity (``att_course_bias_state``, ``att_gnss_gravity_aids_yaw``) ψ and the course
bias c are told apart only in turns, so such differences stay on that weakly observed
direction: synthetic 70 ms late turn, yaw 0.135° RMS from the in-order run
transported, 0.134° fused at its own time by a clock that lags only in the late run,
0 with the same horizon in both (docs/ekf.md "σ on the simulated flights, late fixes
with the course bias, and the default"). The cost of a horizon: the clock stops only
at IMU samples, so at 2.5 Hz it lags a whole sample and corrections reach the output
that much later (alfa_2hz median roll 2.59 → 2.81° at H = 0.25 s).
"""

from __future__ import annotations

import bisect
from typing import Any, List, Tuple

#: fusion order among measurements of the same instant: GNSS gravity, then the
#: accelerometer (headings are fused before both, as the clock reaches them)
GRAVITY, ACCEL = 0, 1


class HorizonQueue:
    """Accelerometer and GNSS-gravity measurements waiting for the delayed clock."""

    def __init__(self) -> None:
        self._keys: List[Tuple[float, int, int]] = []
        self._items: List[Tuple[int, Any]] = []
        self._count = 0

    def clear(self) -> None:
        self._keys.clear()
        self._items.clear()

    def __len__(self) -> int:
        return len(self._keys)

    def push(self, time_s: float, kind: int, payload: Any) -> None:
        """A measurement valid at ``time_s``; kept in (time, kind, arrival) order, so
        the fusion order does not depend on when it arrived."""
        self._count += 1
        key = (time_s, kind, self._count)
        i = bisect.bisect_right(self._keys, key)
        self._keys.insert(i, key)
        self._items.insert(i, (kind, payload))

    def pop_due(self, clock_s: float) -> List[Tuple[int, Any]]:
        """The measurements at or before ``clock_s``, oldest first."""
        n = bisect.bisect_right(self._keys, (clock_s, 2, 0))
        if n == 0:
            return []
        out = self._items[:n]
        del self._keys[:n]
        del self._items[:n]
        return out
