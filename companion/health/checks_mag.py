"""Magnetometer vs rotation: the body-frame field may change only as the body turns.

For a field constant in NED, ``B_b = C_bn B_n`` and ``dC_bn/dt = −[ω×] C_bn`` give

    dB_b/dt = −ω × B_b = B_b × ω                                          (1)

(ω the body rates, FRD). Anything else that moves the measured field — a hard-iron
step, a current loop or a servo switching on, a disturbance whose direction or size
changes — shows up as ``r = B_meas − B_pred``, where ``B_pred`` is the last field
carried forward through (1) with the AHRS body rates. ``B_pred`` is pulled towards
the measurement with a time constant τ_c (a complementary filter), so r is a
high-pass of the unexplained change: a step d gives r(0) = d decaying over τ_c, a
disturbance changing at rate ḋ a steady r ≈ ḋ τ_c.

Why this and not the field magnitude alone (``mag~earth_field``): a disturbance d
perpendicular to the Earth field changes |B| by only |d|²/2|B| (issue 14 item 5,
3 µT for 17.5 µT on 0.5 G), while (1) sees all three components. Unlike the
levelled field or inclination it reads no attitude, so an AHRS attitude error does
not enter (that version blamed the compass for an injected AHRS bias), nor does
compass deviation with heading (a calibrated field's residual hard iron h enters
only through its rotation, ≈ |ω| h τ_c in a turn, learned into σ).

The rates are the AHRS's (ATTITUDE rollspeed…: bias-corrected, so a raw gyro bias
β does not appear as a steady β|B|τ_c); sources ``(mag, ahrs)``. A gyro fault
therefore does not reach this check, and the AHRS rates are themselves checked by
``gyro~ahrs_rate``.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Deque, Optional, Tuple

from .buffers import SampleBuffers
from .checkbase import CheckStatus, CrossCheck, EpochInputs, VectorResidual, finite3
from .residuals import ResidualSpec

Vec = Tuple[float, float, float]


def rotate_field(b: Vec, rate: Vec, dt: float) -> Vec:
    """Carry a body-frame field ``b`` over ``dt`` with constant body rates ``rate``:
    the exact solution of (1), a rotation of ``b`` by the angle −|ω|dt about ω/|ω|
    (Rodrigues: b cosφ + (b × u) sinφ + u (u·b)(1 − cosφ), φ = |ω| dt)."""
    wx, wy, wz = rate
    w = math.sqrt(wx * wx + wy * wy + wz * wz)
    phi = w * dt
    if phi < 1e-12:
        return b
    ux, uy, uz = wx / w, wy / w, wz / w
    bx, by, bz = b
    c, s = math.cos(phi), math.sin(phi)
    dot = (ux * bx + uy * by + uz * bz) * (1.0 - c)
    cx, cy, cz = by * uz - bz * uy, bz * ux - bx * uz, bx * uy - by * ux  # b × u
    return (bx * c + cx * s + ux * dot, by * c + cy * s + uy * dot, bz * c + cz * s + uz * dot)


class MagVsAhrsRotation(CrossCheck):
    """Compass field change − the change the AHRS body rates explain (eq. 1 in the
    module docstring), per body axis, high-passed over τ_c."""

    name, sources, unit = "mag~ahrs_rotation", ("mag", "ahrs"), "G"

    def __init__(self, buffers: SampleBuffers, spec: ResidualSpec, tau_s: float = 5.0,
                 max_gap_s: float = 1.0):
        super().__init__()
        self.buf = buffers
        self.tau_s = tau_s
        self.max_gap_s = max_gap_s
        self.residual = VectorResidual(self.name, ("x", "y", "z"), spec)
        self._rates: Deque[Tuple[float, Vec]] = deque(maxlen=50)
        self._pred: Optional[Vec] = None
        self._pred_t: Optional[float] = None
        self._last_mag_t: Optional[float] = None

    def _mean_rate(self, t0: float, t1: float) -> Optional[Vec]:
        """Mean AHRS rate over [t0, t1]; the nearest sample when none falls inside
        (a 2.5 Hz ATTITUDE stream against a faster compass)."""
        inside = [w for t, w in self._rates if t0 <= t <= t1]
        if not inside:
            best = min(self._rates, key=lambda tw: abs(tw[0] - 0.5 * (t0 + t1)), default=None)
            if best is None or abs(best[0] - t1) > self.max_gap_s:
                return None
            inside = [best[1]]
        n = len(inside)
        return tuple(sum(w[i] for w in inside) / n for i in range(3))

    def evaluate(self, now: float, epoch: EpochInputs) -> CheckStatus:
        ahrs = epoch.ahrs
        if epoch.new_ahrs and ahrs.rates_rad_s is not None and finite3(ahrs.rates_rad_s):
            self._rates.append((ahrs.time_s, tuple(ahrs.rates_rad_s)))
        m = self.buf.mag
        if m is None or m.time_s == self._last_mag_t:
            return self.hold(now)
        self._last_mag_t = m.time_s
        b = tuple(m.field_gauss)
        res = None
        prev_t = self._pred_t
        rate = None
        if prev_t is not None and 0.0 < m.time_s - prev_t <= self.max_gap_s and \
                now - m.time_s <= 0.5:
            rate = self._mean_rate(prev_t, m.time_s)
        if rate is None or self._pred is None:
            self._pred = b  # (re)start: nothing to compare with yet
        else:
            dt = m.time_s - prev_t
            p = rotate_field(self._pred, rate, dt)
            res = (b[0] - p[0], b[1] - p[1], b[2] - p[2])
            k = dt / (self.tau_s + dt)
            self._pred = (p[0] + k * res[0], p[1] + k * res[1], p[2] + k * res[2])
        self._pred_t = m.time_s
        st = self.residual.update(now, res, learn=epoch.suspicious.isdisjoint(self.sources))
        return self.verdict(now, st)
