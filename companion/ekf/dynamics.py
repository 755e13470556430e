"""Dynamics detector (thesis ch. 5 §2.1.2.2, eq. 20-22).

The accelerometer may aid the attitude only while it senses gravity alone. Three
quantities are monitored and *all* must stay under their thresholds throughout the
last ``window_s`` (0.5 s in the thesis):

1. ``|‖f‖ - 1 g| < threshold_ACC``              (eq. 20)
2. ``‖ω - b_g‖ < threshold_GYR``                (eq. 21)
3. ``|ψ̇| < threshold_ARS``, ψ̇ from eq. (22)

Implemented in O(1): remember when any condition was last violated; the state is
"steady" once ``window_s`` has passed since then (and since the detector started).
"""

from __future__ import annotations

import math
from typing import Optional

from ..physics import G0
from .config import EkfConfig

DEG = math.pi / 180.0


class DynamicsDetector:
    """Decides from accel norm, gyro and heading rate over a window whether the aircraft is
    manoeuvring (accelerometer aiding off)."""

    def __init__(self, config: EkfConfig = EkfConfig()) -> None:
        self.window_s = config.dyn_window_s
        self.accel_threshold_m_s2 = config.dyn_accel_threshold_g * G0
        self.gyro_threshold_rad_s = config.dyn_gyro_threshold_deg_s * DEG
        self.heading_rate_threshold_rad_s = config.dyn_heading_rate_threshold_deg_s * DEG
        self.reset()

    def reset(self) -> None:
        self._start_s: Optional[float] = None
        self._last_violation_s: Optional[float] = None
        self.steady = False
        #: which condition failed last ("accel", "gyro", "heading_rate") or ""
        self.reason = "warm-up"

    def update_gyro(self, time_s: float, gyro_norm: float, heading_rate: float) -> None:
        """Conditions 2 and 3 at ``time_s`` (bias-corrected rates)."""
        self._touch(time_s)
        if not gyro_norm < self.gyro_threshold_rad_s:
            self._violate(time_s, "gyro")
        elif not abs(heading_rate) < self.heading_rate_threshold_rad_s:
            self._violate(time_s, "heading_rate")

    def update_accel(self, time_s: float, accel_norm: float) -> None:
        """Condition 1 at ``time_s``."""
        self._touch(time_s)
        if not abs(accel_norm - G0) < self.accel_threshold_m_s2:
            self._violate(time_s, "accel")

    def evaluate(self, time_s: float) -> bool:
        """True when all conditions held throughout the window ending at ``time_s``."""
        if self._start_s is None:
            self.steady = False
            return False
        since = self._start_s if self._last_violation_s is None else self._last_violation_s
        self.steady = time_s - since >= self.window_s
        if self.steady:
            self.reason = ""
        return self.steady

    def steady_at_rest(self, time_s: float, gyro, accel) -> bool:
        """The start's check: all three conditions on raw rates and the
        accelerometer-levelled angles (no attitude yet); True once steady."""
        fx, fy, fz = accel
        roll = math.atan2(-fy, -fz)
        pitch = math.atan2(fx, math.hypot(fy, fz))
        cp = max(math.cos(pitch), 0.1)
        p, q, r = gyro
        heading_rate = (q * math.sin(roll) + r * math.cos(roll)) / cp  # eq. (22)
        self.update_gyro(time_s, math.sqrt(p * p + q * q + r * r), heading_rate)
        self.update_accel(time_s, math.sqrt(fx * fx + fy * fy + fz * fz))
        return self.evaluate(time_s)

    def _touch(self, time_s: float) -> None:
        if self._start_s is None:
            self._start_s = time_s

    def _violate(self, time_s: float, reason: str) -> None:
        if self._last_violation_s is None or time_s > self._last_violation_s:
            self._last_violation_s = time_s
        self.reason = reason
