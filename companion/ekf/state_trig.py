"""The attitude filter's state with its sines, cosines and quaternion, computed once.

Per filter step the same trigonometry of the Euler state ``Θ = (φ, θ, ψ)`` was asked
for four times: by the prediction's Jacobian (eq. 16, ``E(φ, θ)`` with cos θ floored),
by the dynamics detector's heading rate (eq. 22), by the kinematic compensation's
track-rate term and by the real-time output, which rotates the delayed attitude
``q_del = q(Θ)`` forward (thesis Fig. 8.1); the prediction's exact rotation starts
from that same ``q(Θ)``. :class:`StateTrig` keeps them for the state whose floats it
was computed from (the key is the state itself, so a state written in place is
never answered with stale values); every value is the same double as before
(issue 15: the same expressions, evaluated once).
"""

from __future__ import annotations

import math

from .rotations import quat_from_euler


class StateTrig:
    """``(φ, θ, ψ, b_x, b_y, b_z)`` of the filter state with E(φ, θ)'s terms and q(Θ)."""

    __slots__ = ("cos_floor", "_key", "_terms", "_quat")

    def __init__(self, cos_floor: float) -> None:
        self.cos_floor = cos_floor
        self._key = None
        self._terms = None
        self._quat = None

    def terms(self, state: list) -> tuple:
        """``(sr, cr, sp, cp, tp)`` of ``state = [φ, θ, ψ, b_x, b_y, b_z]`` (cp floored:
        ``AttitudeEkf._euler_rate_terms``)."""
        if state[:2] != self._key:
            self._update(state)
        return self._terms

    def quat(self, state: list) -> tuple:
        """``rotations.quat_from_euler(φ, θ, ψ)`` of the state."""
        if self._quat is None or self._quat[0] != state[:3]:
            self._quat = (state[:3], quat_from_euler(state[0], state[1], state[2]))
        return self._quat[1]

    def seed(self, angles: list, q: tuple) -> None:
        """Take ``q`` as q(Θ) of ``angles`` (the prediction's own rotated quaternion:
        ``quat_from_euler`` of its Euler angles is ±q to rounding, so the output and the
        next prediction start from it instead of recomputing it)."""
        self._quat = (angles, q)

    def _update(self, state: list) -> None:
        roll, pitch = state[0], state[1]
        sr, cr = math.sin(roll), math.cos(roll)
        cp = math.cos(pitch)
        floor = self.cos_floor
        if abs(cp) < floor:
            cp = math.copysign(floor, cp if cp != 0.0 else 1.0)
        sp = math.sin(pitch)
        self._key = state[:2]
        self._terms = (sr, cr, sp, cp, sp / cp)
