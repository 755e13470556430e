"""The accelerometer's gravity direction, eq. (17): its model, Jacobian and χ² gate.

``h(φ, θ) = (sin θ, −sin φ cos θ, −cos φ cos θ)`` (FRD, f ≈ −g; thesis eq. 8.3).

The gate (``att_accel_gate_nis``, issue H4) rejects a direction too far from the
state's: a manoeuvre the dynamics detector let through. Alone it has no way back
when the state itself is off (e.g. after a manoeuvre it passed) and P has converged:
an EKF 15° off in level flight waited 144 s for its first accepted update
(review21c, gate_lockout). As PX4 EKF2 does on an innovation-check timeout, a run of
rejections that lasts ``att_accel_gate_timeout_s`` and counts at least
``att_accel_gate_timeout_count`` updates inflates the roll/pitch variance by the
start-up one (``att_p0_angle_deg``²), so the next update can pass. Only rejections
while the gyro's heading rate ψ̇ (eq. 22) is under ``att_accel_gate_timeout_max_turn_deg_s``
count, and a turn ends the run: in a turn the specific force is the one off, not the
state (a 12°/s turn at 25 Hz with the dynamics detector disabled, gate alone: roll
RMS 0.98° without a timeout, 13.6° with one that ignored the turn). The count guards
the low rates: in a turn the detector passes few updates (px4_highrate, 130 s GNSS
outage: longest run 30 rejections over 13 s, all rightly).
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np


def accel_h(x):
    """The expected gravity direction of the state ``x`` (column), eq. (17)/(8.3)."""
    roll, pitch = x[0, 0], x[1, 0]
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    return np.array([[sp], [-sr * cp], [-cr * cp]])


def accel_H(x):
    """∂h/∂(φ, θ) of :func:`accel_h` (zero for the other states)."""
    roll, pitch = x[0, 0], x[1, 0]
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    H = np.zeros((3, x.shape[0]))
    H[:, :2] = ((0.0, cp), (-cr * cp, sr * sp), (sr * cp, cr * sp))
    return H


class GateTimeout:
    """Counts an unbroken run of gate rejections; says when it has lasted too long."""

    def __init__(self, timeout_s: float, min_count: int, max_turn_rad_s: float) -> None:
        self.timeout_s = timeout_s
        self.min_count = min_count
        self.max_turn_rad_s = max_turn_rad_s
        self._since: Optional[float] = None
        self._count = 0
        #: inflations so far (diagnostics)
        self.inflations = 0

    def accepted(self) -> None:
        self._since, self._count = None, 0

    def rejected(self, time_s: float, turn_rate_rad_s: float) -> bool:
        """Record a rejection at ``time_s``; True when the run has timed out (the
        caller inflates P; the run starts again). A turn ends the run."""
        if not turn_rate_rad_s < self.max_turn_rad_s:
            self.accepted()
            return False
        if self._since is None or time_s < self._since:
            self._since, self._count = time_s, 0
        self._count += 1
        if self.timeout_s > 0.0 and time_s - self._since >= self.timeout_s \
                and self._count >= self.min_count:
            self.inflations += 1
            self._since, self._count = None, 0
            return True
        return False
