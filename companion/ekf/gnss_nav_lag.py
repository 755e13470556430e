"""How late the receiver's fixes are stamped, from the autopilot's navigation velocity (issue 13).

What a GNSS fix's time stamp means depends on who wrote it. ArduPilot stamps
GPS_RAW_INT ``time_usec`` with its own clock when the receiver's message reached it
(``last_fix_time_ms``), so the velocity describes an instant the receiver's latency
earlier (0.1-0.2 s; ArduPilot's own EKF removes it with GPS_DELAY_MS / EK3_GPS_DELAY).
A log rebuilt from the navigation solution (the ``alfa_2hz`` flights: MAVROS
``local_position/velocity``) has no such lag, and a fix timed at its arrival
(UNIX ``time_usec``) has more. One configured ``gnss_delay_s`` cannot fit them all:
with the yaw-aiding filter (option B of docs/ekf.md "Course bias"), every fix fused
0.18 s before its stamp brings the 10 Hz tlog's EKF heading from 10.3 to 4.1° and
costs the alfa_2hz flights 0.46° median roll (docs/ekf.md "GNSS time stamps").

GLOBAL_POSITION_INT carries the autopilot's fused velocity with its ``time_boot_ms``;
that solution is latency-compensated (its EKF fuses the fix at the fix's instant and
predicts to the present with the IMU). So the receiver's lateness ``L`` is the shift
that best aligns the two velocity streams, horizontal components:

    J(L) = Σ_k λ^(t_now − t_k) · ‖v_fix,k − v_nav(t_k − L)‖²                     (1)

with ``v_nav`` interpolated linearly between its samples and λ the forgetting over
``memory_s``. ``L`` is the parabolic minimum of J on a grid; it is used once the grid's
spread, normalised by the residual variance at the minimum, (mean J − min J) /
(min J / n), exceeds ``min_information`` (χ²-like: in straight, steady flight every
lag fits equally). The variance has a floor at the cm/s quantisation, so identical
streams give a finite margin and L = 0. Only the timing is taken from the autopilot,
never its attitude; the estimate is bounded by the grid. A fix is scored once the
navigation velocity covers its instant (the two streams arrive interleaved).

Measured (``benchmarks/bench_link_lateness.py``): the real 10 Hz tlog 0.16 s
(converged 3 s into the log), the ten alfa_2hz flights 0.00 s, JSBSim 0.15 s (its
receiver's ``latency_s``).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Deque, Iterable, Optional, Sequence, Tuple

import numpy as np

from ..samples import NAV_SOLUTION_INSTANCE, GpsSample
from .gnss_lag import parabolic_minimum
from .row_deque import RowDeque

#: the grid of candidate lags, 0 … gnss_nav_lag_max_s, s
NAV_LAG_STEP_S = 0.02
#: the residual's floor, (m/s)²: the cm/s quantisation of MAVLink velocities
RESIDUAL_FLOOR = 1e-4


class NavVelocityLag:
    """The receiver fixes' lateness against the autopilot's navigation velocity, eq. (1)."""

    def __init__(self, lags: Sequence[float], memory_s: float, min_information: float) -> None:
        self.lags = np.asarray(lags, float)
        # fl(t − L) is monotone in L: the targets' extremes are t − these, exactly
        self._lag_min = float(self.lags.min())
        self._lag_max = float(self.lags.max())
        self.memory_s = memory_s
        self.min_information = min_information
        self._nav = RowDeque(3)  # rows (t, v_N, v_E)
        self._pending: Deque[Tuple[float, float, float]] = deque()
        self._cost = np.zeros(self.lags.size)
        self._n = 0.0
        self._last_t: Optional[float] = None
        self.lag_s: Optional[float] = None
        self.information = 0.0

    @classmethod
    def from_config(cls, config) -> "NavVelocityLag":
        n = int(round(config.gnss_nav_lag_max_s / NAV_LAG_STEP_S))
        return cls([i * NAV_LAG_STEP_S for i in range(n + 1)], config.gnss_lag_memory_s,
                   config.gnss_lag_min_information)

    def add_nav(self, time_s: float, vn: float, ve: float) -> None:
        """One navigation-solution velocity (GLOBAL_POSITION_INT), its own time."""
        if not (math.isfinite(time_s) and math.isfinite(vn) and math.isfinite(ve)):
            return
        if self._nav and time_s <= self._nav.last():
            if time_s < self._nav.last() - 1.0:  # clock restarted: start over
                self._nav.clear()
                self._pending.clear()
            else:
                return
        self._nav.append((time_s, vn, ve))
        keep = time_s - self._lag_max - 2.0
        while len(self._nav) > 2 and self._nav.second() < keep:
            self._nav.popleft()
        while self._pending and self._pending[0][0] <= time_s:
            self._score(*self._pending.popleft())

    def add_fix(self, time_s: float, vn: float, ve: float) -> None:
        """One receiver velocity with its time stamp; scored once the navigation
        velocity covers its instant."""
        if math.isfinite(time_s) and math.isfinite(vn) and math.isfinite(ve):
            self._pending.append((time_s, vn, ve))
            while self._pending and self._pending[0][0] < time_s - 2.0:
                self._pending.popleft()  # no navigation velocity comes for these

    def add_sample(self, sample) -> None:
        """A time-aligned ``GpsSample``: the navigation solution or the primary receiver."""
        vel = sample.vel_ne_m_s
        if not sample.has_fix or vel is None:
            return
        if sample.instance == NAV_SOLUTION_INSTANCE:
            self.add_nav(sample.time_s, vel[0], vel[1])
        elif sample.instance == 0:
            self.add_fix(sample.time_s, vel[0], vel[1])

    def _score(self, t: float, vn: float, ve: float) -> None:
        if t - self._lag_max < self._nav.first() or t - self._lag_min > self._nav.last():
            return
        targets = t - self.lags
        nav = self._nav.array
        en = vn - np.interp(targets, nav[:, 0], nav[:, 1])
        ee = ve - np.interp(targets, nav[:, 0], nav[:, 2])
        decay = 1.0 if self._last_t is None else math.exp(-max(t - self._last_t, 0.0) / self.memory_s)
        self._last_t = t
        self._cost = decay * self._cost + en * en + ee * ee
        self._n = decay * self._n + 1.0
        # (the ufunc reductions ndarray.min/mean call, without their Python wrappers:
        # the same doubles; mean = sum / count as numpy divides it)
        cost = self._cost
        cost_min = float(np.minimum.reduce(cost))
        floor = max(cost_min, RESIDUAL_FLOOR * self._n)
        self.information = float((np.add.reduce(cost) / cost.size - cost_min) / (floor / self._n))
        if self.information >= self.min_information:
            self.lag_s = parabolic_minimum(self.lags, self._cost)


def nav_lag_of(samples: Iterable, config) -> Optional[float]:
    """The receiver's lateness over a whole stream of time-aligned samples (those that
    are not GNSS fixes are skipped); None while straight flight leaves it unknown."""
    est = NavVelocityLag.from_config(config)
    for sample in samples:
        if isinstance(sample, GpsSample):
            est.add_sample(sample)
    return est.lag_s
