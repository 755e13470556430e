"""The hardware AHRS as the frontend's first provider, propagated with the gyro.

The autopilot's attitude often arrives slowly (ATTITUDE at 2.5 Hz in ArduPlane
logs, the IMU sometimes at 2.5 Hz too); between its samples the last attitude is
carried forward with the body rates through the Euler kinematics of Kosacki & Tomczyk
eq. (1), integrated over the *real* interval: the body rate is interpolated
linearly between consecutive gyro samples and the kinematics are integrated in
sub-steps of at most ``substep_s`` (midpoint rule), so a 0.4 s gap between two
2.5 Hz gyro samples is integrated whole, not clamped. Between the last gyro
sample and the epoch time the last rate is held (an epoch driven by GPS while the
IMU is silent gets the attitude *now*, not at the last IMU sample). Each new AHRS
sample resets the propagation, so the gyro's bias only acts over one AHRS period.
An attitude that arrives after newer gyro samples (samples are released on arrival,
issue 15) is carried through those samples at once, from its own time stamp.

The AHRS counts as present for ``max_age_s`` after its last sample; after that it
is gone (no stale values). Gyro gaps longer than ``max_step_s`` are not
integrated (the attitude is then held until the next AHRS sample).

Uncertainty (:meth:`AhrsTracker.sigma`): the AHRS's own ``sigma_rad`` plus, for
the propagated part, a rate-error term that grows with the time since the AHRS
sample: held/interpolated rates miss the rate change over the interval, about
½·|Δω|·Δt where Δω is the change between the last two gyro samples.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Deque, Optional, Tuple

from ..physics import wrap_2pi, wrap_pi

AHRS_SOURCES = ("ATTITUDE", "ATTITUDE_QUATERNION", "ATT")
#: gyro steps held before they are applied anyway (nothing read the attitude)
MAX_PENDING = 64


HALF_PI = 0.5 * math.pi


def _propagate(att, w0, w1, dt: float, substep_s: float):
    """Integrate eq. (1) over ``dt`` with the body rate going linearly from w0 to w1.

    Per sub-step (midpoint rule): the rate at the sub-step's midpoint, then
    :func:`~.signals.euler_rates` written out (the same operations in the same order,
    so the same numbers; this runs for every gyro sample)."""
    roll, pitch, yaw = att
    n = max(1, int(math.ceil(dt / substep_s)))
    h = dt / n
    p0, q0, r0 = w0
    dp, dq, dr = w1[0] - p0, w1[1] - q0, w1[2] - r0
    sin, cos = math.sin, math.cos
    for k in range(n):
        a = (k + 0.5) / n  # midpoint of the sub-step
        p, q, r = p0 + a * dp, q0 + a * dq, r0 + a * dr
        sr, cr = sin(roll), cos(roll)
        cp = cos(pitch)
        if abs(cp) < 1e-3:
            cp = math.copysign(1e-3, cp)
        tp = sin(pitch) / cp
        qr = q * sr + r * cr
        roll += (p + qr * tp) * h
        x = pitch + (q * cr - r * sr) * h
        x = x if x < HALF_PI else HALF_PI  # = max(-π/2, min(π/2, x)), NaN included
        pitch = x if x > -HALF_PI else -HALF_PI
        yaw += (qr / cp) * h
    return wrap_pi(roll), pitch, wrap_2pi(yaw)


class AhrsTracker:
    """The autopilot's last attitude, carried forward with the gyro (eq. 1) until the next one."""

    def __init__(self, max_age_s: float = 0.6, propagate: bool = True,
                 max_step_s: float = 0.6, substep_s: float = 0.02):
        self.max_age_s = max_age_s
        self.propagate = propagate
        self.max_step_s = max_step_s
        self.substep_s = substep_s
        self._base: Optional[Tuple[float, float, float, float]] = None  # t, roll, pitch, yaw
        self._state: Optional[list] = None  # [t, roll, pitch, yaw] propagated to the last gyro
        #: gyro steps (t, w, previous gyro sample) not yet applied to _state: the
        #: propagation runs when the attitude is read (same steps, same order, same
        #: numbers), so gyro samples followed by a new AHRS sample before any read
        #: cost nothing (e.g. the output predictor while the EKF is passed through)
        self._pending: list = []
        self._gyro: Optional[Tuple[float, Tuple[float, float, float]]] = None  # last (t, w)
        #: the last two gyro rates (|Δω| between them, for sigma)
        self._rate_pair = None
        #: gyro samples of the last max_age_s: an attitude older than some of them
        self._recent: Deque[Tuple[float, Tuple[float, float, float]]] = deque()

    def on_attitude(self, t: float, roll: float, pitch: float, yaw: float) -> None:
        isfinite = math.isfinite
        if not (isfinite(t) and isfinite(roll) and isfinite(pitch) and isfinite(yaw)):
            return
        self._base = (t, roll, pitch, yaw)
        self._state = [t, roll, pitch, yaw]
        self._pending.clear()  # those steps would only have moved the replaced state
        if self.propagate:
            # Released on arrival, the attitude may come after gyro samples newer than
            # it (the link, issue 15): carry it through them as if it had come first.
            # (_recent's times increase: those samples are its tail, found from the end)
            recent = self._recent
            n = i = len(recent)
            while i > 0 and recent[i - 1][0] > t:
                i -= 1
            prev = recent[i - 1] if i > 0 else None
            for j in range(i, n):
                g = recent[j]
                self._advance(g[0], g[1], prev)
                prev = g

    def _rate_at(self, t: float, w1, t1: float, g=None):
        """Body rate at ``t`` (between the previous gyro sample ``g`` and (t1, w1))."""
        if g is None or not g[0] < t1 or t1 - g[0] > self.max_step_s or t < g[0]:
            return w1
        a = (t - g[0]) / (t1 - g[0])
        u = g[1]
        return (u[0] + a * (w1[0] - u[0]), u[1] + a * (w1[1] - u[1]), u[2] + a * (w1[2] - u[2]))

    def _advance(self, t: float, w, prev) -> None:
        """Propagate the state to the gyro sample (t, w); ``prev`` = the one before it."""
        s = self._state
        dt = t - s[0]
        if dt > self.max_step_s:  # a gap: hold the attitude until the next AHRS sample
            s[0] = t
        elif dt > 0.0:
            w0 = self._rate_at(s[0], w, t, prev)
            s[1], s[2], s[3] = _propagate(s[1:], w0, w, dt, self.substep_s)
            s[0] = t

    def _catch_up(self) -> None:
        """Apply the pending gyro steps to the state, in their order."""
        pending = self._pending
        for t, w, prev in pending:
            self._advance(t, w, prev)
        pending.clear()

    def on_gyro(self, t: float, gyro) -> None:
        w = gyro if type(gyro) is tuple else tuple(gyro)
        if len(w) != 3:
            raise ValueError("a gyro sample has three components")
        isfinite = math.isfinite
        if not (isfinite(w[0]) and isfinite(w[1]) and isfinite(w[2])) or not isfinite(t):
            return
        if self._state is not None and self.propagate:
            self._pending.append((t, w, self._gyro))
            if len(self._pending) >= MAX_PENDING:
                self._catch_up()  # bounded memory when nothing reads the attitude
        recent = self._recent
        if not recent or t > recent[-1][0]:
            recent.append((t, w))
            while recent[0][0] < t - self.max_age_s:
                recent.popleft()
        g = self._gyro
        if g is None or t > g[0]:
            if g is not None:
                self._rate_pair = (g[1], w)
            self._gyro = (t, w)

    def current(self, now: float, use_gyro: bool):
        """(roll, pitch, yaw) or ``None`` when the last sample is older than max age."""
        if self._base is None or now - self._base[0] > self.max_age_s:
            return None
        s = self._state
        if not (use_gyro and self.propagate and s is not None):
            return self._base[1], self._base[2], self._base[3]
        if self._pending:
            self._catch_up()
        g = self._gyro
        ahead = now - s[0]
        if g is None or not 0.0 < ahead <= self.max_step_s or now - g[0] > self.max_step_s:
            return s[1], s[2], s[3]
        return _propagate(s[1:], g[1], g[1], ahead, self.substep_s)  # hold the last rate

    def age(self, now: float) -> Optional[float]:
        """Seconds since the last AHRS sample (``None`` without one)."""
        return None if self._base is None else now - self._base[0]

    @property
    def rate_change(self) -> float:
        """|Δω| between the last two gyro samples, rad/s (0 before two)."""
        pair = self._rate_pair
        if pair is None:
            return 0.0
        return math.sqrt(sum((v - u) ** 2 for u, v in zip(pair[0], pair[1])))

    def sigma(self, now: float, sigma_rad: float, use_gyro: bool) -> float:
        """1-σ of :meth:`current` (roll/pitch; heading: twice), see the module docstring."""
        age = self.age(now)
        if age is None or not (use_gyro and self.propagate):
            return sigma_rad
        return math.hypot(sigma_rad, 0.5 * self.rate_change * max(age, 0.0))
