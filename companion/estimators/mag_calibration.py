"""In-flight magnetometer calibration against the trusted AHRS attitude.

Model (hard iron): B_body = Rᵀ(Φ, Θ, Ψ)·m_NED + b. While the hardware AHRS is
healthy its attitude gives R, so the Earth field m_NED and the hard-iron offset b
(six unknowns) follow by recursive least squares (Kalman form, one scalar update
per axis, slow forgetting). The corrected field B − b then feeds the
tilt-compensated heading of §2.5 and ``heading_mag``; the field's azimuth
atan2(m_E, m_N) is the declination. Frozen while the AHRS is not trusted.

Why: small airframes (the ALFA Carbon-Z is electric) fly with large, uncalibrated
offsets; on the real ArduPlane log the raw compass heading is off by ~24° RMS, and a
fit of this model on the first half of the flight leaves ~6° on the second half.
"""

from __future__ import annotations

import math
from typing import Optional, Tuple


def _dcm(roll: float, pitch: float, yaw: float):
    """Body→NED rotation (ZYX Euler)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return ((cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy),
            (cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy),
            (-sp, sr * cp, cr * cp))


class MagCalibrator:
    """RLS estimate of [m_N, m_E, m_D, b_x, b_y, b_z] (gauss)."""

    def __init__(self, memory_s: float = 600.0, min_learn_s: float = 20.0,
                 noise_gauss: float = 0.02, max_rate_hz: float = 10.0):
        self.memory_s = memory_s
        self.min_learn_s = min_learn_s
        self.r = noise_gauss ** 2
        self.min_dt = 1.0 / max_rate_hz
        self.x = [0.2, 0.0, 0.4, 0.0, 0.0, 0.0]
        self.P = [[(0.5 ** 2 if i == j else 0.0) for j in range(6)] for i in range(6)]
        self.learn_time_s = 0.0
        self._last_t: Optional[float] = None
        #: running mean square of the model residual (gauss²): how well this
        #: compass fits a fixed Earth field + hard iron — used to pick a compass
        self.residual_ms = 1.0

    @property
    def ready(self) -> bool:
        return self.learn_time_s >= self.min_learn_s

    @property
    def offset(self) -> Tuple[float, float, float]:
        return self.x[3], self.x[4], self.x[5]

    @property
    def declination_rad(self) -> float:
        return math.atan2(self.x[1], self.x[0])

    def correct(self, field) -> Tuple[float, float, float]:
        if not self.ready:
            return tuple(field)
        return field[0] - self.x[3], field[1] - self.x[4], field[2] - self.x[5]

    def wants(self, t: float) -> bool:
        """False when :meth:`update` at ``t`` would skip the sample (within the
        ``max_rate_hz`` interval of the last one): the caller need not get an attitude."""
        return self._last_t is None or not t - self._last_t < self.min_dt

    def update(self, t: float, field, roll: float, pitch: float, yaw: float) -> None:
        if self._last_t is not None:
            dt = t - self._last_t
            if dt < self.min_dt:
                return
            dt = min(dt, 0.5)
        else:
            dt = 0.0
        self._last_t = t
        isfinite = math.isfinite
        if not (isfinite(field[0]) and isfinite(field[1]) and isfinite(field[2])
                and isfinite(roll) and isfinite(pitch) and isfinite(yaw)):
            return
        lam = math.exp(-dt / self.memory_s) if dt > 0 else 1.0
        if lam < 1.0:
            for row in self.P:  # (unrolled: the same divisions, a third of the time)
                row[0] /= lam
                row[1] /= lam
                row[2] /= lam
                row[3] /= lam
                row[4] /= lam
                row[5] /= lam
        c = _dcm(roll, pitch, yaw)
        P, x = self.P, self.x
        for axis in range(3):
            # z_axis = Σ_k C[k][axis]·m_k + b_axis  (Rᵀ row = column of C)
            # h = [C[0][axis], C[1][axis], C[2][axis], e_axis]: the products with its
            # three zeros are skipped (adding ±0.0 changes no sum: same results)
            h0, h1, h2 = c[0][axis], c[1][axis], c[2][axis]
            b = 3 + axis
            ph = [row[0] * h0 + row[1] * h1 + row[2] * h2 + row[b] for row in P]
            p0, p1, p2, p3, p4, p5 = ph
            s = self.r + (h0 * p0 + h1 * p1 + h2 * p2 + ph[b])
            k = (p0 / s, p1 / s, p2 / s, p3 / s, p4 / s, p5 / s)
            innov = field[axis] - (h0 * x[0] + h1 * x[1] + h2 * x[2] + x[b])
            if dt > 0.0:
                self.residual_ms += min(1.0, dt / 20.0) * (innov * innov - self.residual_ms)
            for i in range(6):
                x[i] += k[i] * innov
            for row, ki in zip(P, k):  # P -= k·phᵀ, unrolled (the same operations)
                row[0] -= ki * p0
                row[1] -= ki * p1
                row[2] -= ki * p2
                row[3] -= ki * p3
                row[4] -= ki * p4
                row[5] -= ki * p5
        self.learn_time_s += dt
