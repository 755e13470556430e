"""Late measurements: fusing a sample at its own time stamp when the filter is past it.

The time base releases every sample on arrival (no global reorder wait), so a GNSS
fix can reach the attitude filter after the filter's (delayed, thesis ch. 8) clock
has passed the fix's own time: by the link's lateness (the real 10 Hz tlog: GPS_RAW_INT
up to 60 ms behind the IMU, ``benchmarks/bench_link_lateness.py``) and, in order too,
by up to one filter step (the fix waits for the first step at or after its time).

Rather than rewinding the whole filter (EKF3 keeps a fusion horizon instead), the
measurement is *transported* to the filter's time with the gyro increment between
the two instants, which the free-running quaternion ``q_raw`` already records
(``docs/ekf.md`` "Late measurements"): the attitude the filter implies at the
measurement's time ``t_m`` is

    q(t_m) = q(t) ⊗ q_raw(t)* ⊗ q_raw(t_m)          (the relation of delayed.py, run back)

so a heading ψ_m valid at ``t_m`` is fused at ``t`` as ψ_m + [ψ(q(t)) − ψ(q(t_m))].
Over the ≤ 1 s this is used for, the attitude between the two instants is gyro
propagation, so this equals fusing at ``t_m`` and predicting forward up to the
process noise added over the interval (neglected: ≤ Q·Δt) and the bias change.
"""

from __future__ import annotations

from collections import deque
from typing import Deque, Optional, Tuple

from .rotations import (Quat, euler_from_quat, quat_conj, quat_from_euler, quat_mul,
                        quat_normalize, wrap_pi)

#: measurements older than this behind the filter are not fused (as before)
MAX_LATE_S = 1.0


class RawAttitudeHistory:
    """The free-running quaternion ``q_raw`` at past filter steps (the last ``MAX_LATE_S``)."""

    def __init__(self) -> None:
        self._entries: Deque[Tuple[float, Quat]] = deque()

    def clear(self) -> None:
        self._entries.clear()

    def add(self, time_s: float, q_raw: Quat) -> None:
        """A filter step the delayed clock has passed (times increase)."""
        entries = self._entries
        entries.append((time_s, q_raw))
        while entries and entries[0][0] < time_s - MAX_LATE_S:
            entries.popleft()

    def at(self, time_s: float, now: Tuple[float, Quat]) -> Optional[Quat]:
        """``q_raw`` at ``time_s`` (normalised linear interpolation between the two
        steps around it; ``now`` = the delayed clock's own step); None when older
        than the history."""
        newer = now
        for entry in reversed(self._entries):
            if entry[0] <= time_s:
                t0, q0 = entry
                t1, q1 = newer
                if t1 <= t0:
                    return q0
                a = (time_s - t0) / (t1 - t0)
                if sum(x * y for x, y in zip(q0, q1)) < 0.0:
                    q1 = tuple(-x for x in q1)
                return quat_normalize(tuple(x + a * (y - x) for x, y in zip(q0, q1)))
            newer = entry
        return None


def heading_change(history: RawAttitudeHistory, ekf, time_s: float,
                   now: Tuple[float, Quat]) -> Optional[float]:
    """ψ(q(t)) − ψ(q(t_m)) of the filter's attitude between the measurement time
    ``time_s`` and the filter's time ``now[0]`` (see the module doc); None if unknown."""
    q_then = history.at(time_s, now)
    if q_then is None:
        return None
    roll, pitch, yaw = ekf.angles()  # (the same floats as the three properties, one read)
    q_t = quat_from_euler(roll, pitch, yaw)
    q_m = quat_mul(q_t, quat_mul(quat_conj(now[1]), q_then))
    return wrap_pi(yaw - euler_from_quat(q_m)[2])
