"""The hardware AHRS as the frontend's first provider, propagated with the gyro.

The autopilot's attitude often arrives slowly (ATTITUDE at 2.5 Hz in the ArduPlane
log); between its samples the last attitude is carried forward with the body rates
through the Euler kinematics of Kosacki & Tomczyk eq. (1). Each new AHRS sample resets it,
so the gyro's bias only acts over one AHRS period. The AHRS counts as present for
``max_age_s`` after its last sample; after that it is gone (no stale values).
"""

from __future__ import annotations

import math
from typing import Optional, Tuple

from ..physics import wrap_2pi, wrap_pi
from .signals import euler_rates

AHRS_SOURCES = ("ATTITUDE", "ATTITUDE_QUATERNION", "ATT")


class AhrsTracker:
    """The autopilot's attitude as a provider, propagated with the gyros between its samples."""

    def __init__(self, max_age_s: float = 0.6, propagate: bool = True,
                 max_step_s: float = 0.25):
        self.max_age_s = max_age_s
        self.propagate = propagate
        self.max_step_s = max_step_s
        self._base: Optional[Tuple[float, float, float, float]] = None  # t, roll, pitch, yaw
        self._state: Optional[list] = None  # [t, roll, pitch, yaw]

    def on_attitude(self, t: float, roll: float, pitch: float, yaw: float) -> None:
        if not all(math.isfinite(v) for v in (t, roll, pitch, yaw)):
            return
        self._base = (t, roll, pitch, yaw)
        self._state = [t, roll, pitch, yaw]

    def on_gyro(self, t: float, gyro) -> None:
        s = self._state
        if s is None or not self.propagate:
            return
        dt = t - s[0]
        if dt <= 0.0:
            return
        if dt > self.max_step_s:  # a gap: stop propagating until the next AHRS sample
            s[0] = t
            return
        p, q, r = gyro
        if not (math.isfinite(p) and math.isfinite(q) and math.isfinite(r)):
            return
        droll, dpitch, dyaw = euler_rates(s[1], s[2], p, q, r)  # eq. 1
        s[1] = wrap_pi(s[1] + droll * dt)
        s[2] = max(-math.pi / 2, min(math.pi / 2, s[2] + dpitch * dt))
        s[3] = wrap_2pi(s[3] + dyaw * dt)
        s[0] = t

    def current(self, now: float, use_gyro: bool):
        """(roll, pitch, yaw) or ``None`` when the last sample is older than max age."""
        if self._base is None or now - self._base[0] > self.max_age_s:
            return None
        if use_gyro and self.propagate and self._state is not None:
            return self._state[1], self._state[2], self._state[3]
        return self._base[1], self._base[2], self._base[3]
