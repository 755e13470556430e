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
from bisect import bisect_left, bisect_right
from collections import deque
from typing import Deque, Optional, Tuple

from .buffers import SampleBuffers
from .checkbase import CheckStatus, CrossCheck, EpochInputs, VectorResidual, finite3
from .models import AHRS_RATE
from .residuals import ResidualSpec

Vec = Tuple[float, float, float]
_SQRT3 = math.sqrt(3.0)


def rate_kink(a: Tuple[float, Vec], b: Tuple[float, Vec], c: Tuple[float, Vec]) -> float:
    """|Δω_bc − Δω_ab·h_bc/h_ab| of three AHRS samples (time, rate): how far the rate
    at ``c`` left the line through ``a`` and ``b``. For a smooth rate it is ≈ h²|ω̈|,
    so the error of linear interpolation over b-c is at most about a kink/8."""
    (ta, wa), (tb, wb), (tc, wc) = a, b, c
    h_ab, h_bc = tb - ta, tc - tb
    if h_ab <= 0.0 or h_bc <= 0.0:
        return 0.0
    f = h_bc / h_ab
    return math.sqrt(sum((wc[i] - wb[i] - f * (wb[i] - wa[i])) ** 2 for i in range(3)))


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
    isolation_sources = ("mag", AHRS_RATE)  # the AHRS's rates, never its attitude

    def __init__(self, buffers: SampleBuffers, spec: ResidualSpec, tau_s: float = 5.0,
                 max_gap_s: float = 1.0):
        super().__init__()
        self.buf = buffers
        self.tau_s = tau_s
        self.max_gap_s = max_gap_s
        self.residual = VectorResidual(self.name, ("x", "y", "z"), spec)
        self._rates: Deque[Tuple[float, Vec]] = deque(maxlen=50)
        #: the times of ``_rates`` (searched by bisection while they rise, see
        #: ``_ordered``) and how many rates were appended / when one went back in time
        self._times: Deque[float] = deque(maxlen=50)
        self._appended = 0
        self._inversion = -10 ** 9
        self._pred: Optional[Vec] = None
        self._pred_t: Optional[float] = None
        #: the prediction's error from interpolated rates (see ``_step``): the part of
        #: the current AHRS interval (added linearly) and the variance of earlier ones
        self._pred_lin = 0.0
        self._pred_var = 0.0
        self._pred_interval: Optional[float] = None
        self._last_mag_t: Optional[float] = None
        #: compass samples (time, field) waiting for an AHRS rate at or after them
        self._pending: Deque[Tuple[float, Vec]] = deque()

    def _ordered(self) -> bool:
        """Whether the held rates' times rise (then every search below bisects; an
        AHRS sample older than the one before it falls back to the linear scans)."""
        return self._inversion <= self._appended - self._rates.maxlen

    def _first_at_or_after(self, t: float) -> Optional[int]:
        """Index of the first held rate with time >= ``t`` (None: none is)."""
        if self._ordered():
            i = bisect_left(self._times, t)
            return i if i < len(self._times) else None
        return next((i for i, (ti, _) in enumerate(self._rates) if ti >= t), None)

    def _rate_at(self, t: float) -> Vec:
        """The AHRS rate at ``t``, linear between the samples either side of it
        (the nearest one outside the samples held)."""
        rates = self._rates
        after = self._first_at_or_after(t)
        if after is None:
            return rates[-1][1]
        if after == 0:
            return rates[0][1]
        (ta, wa), (tb, wb) = rates[after - 1], rates[after]
        f = (t - ta) / (tb - ta) if tb > ta else 1.0
        return (wa[0] + f * (wb[0] - wa[0]), wa[1] + f * (wb[1] - wa[1]), wa[2] + f * (wb[2] - wa[2]))

    def _mean_rate(self, t0: float, t1: float) -> Optional[Tuple[Vec, float]]:
        """Mean AHRS rate over [t0, t1]: the trapezoid of the rates interpolated
        linearly between AHRS samples (issue 13/14: a 1 Hz ATTITUDE stream held for
        up to 0.5 s in a roll-in failed the AHRS by 5σ on the real 10 Hz log thinned
        to 1 Hz; the nearest sample was what a 2.5 Hz stream got before). With it,
        the largest kink of the AHRS rates over the intervals it spans (see
        :func:`rate_kink`): what the interpolation cannot know. None when no AHRS
        sample lies within ``max_gap_s`` of the interval."""
        rates = self._rates
        if not rates or rates[-1][0] < t1 - self.max_gap_s:
            return None
        mid = 0.5 * (t0 + t1)
        if self._ordered():
            # rising times: the nearest to ``mid`` is one of its two neighbours, the
            # samples inside (t0, t1) one slice, those at or before t0 a prefix
            times = self._times
            i = bisect_left(times, mid)
            near = min(abs(times[j] - mid) for j in (i - 1, i) if 0 <= j < len(times))
            if near > self.max_gap_s:
                return None
            lo, hi = bisect_right(times, t0), bisect_left(times, t1)
            held = list(rates)
            inside = held[lo:hi]
            before = held[max(lo - 2, 0):lo]
            after = held[bisect_left(times, t1):][:1]
        else:
            if min(abs(t - mid) for t, _ in rates) > self.max_gap_s:
                return None
            inside = [(t, w) for t, w in rates if t0 < t < t1]
            before = [x for x in rates if x[0] <= t0][-2:]
            after = [x for x in rates if x[0] >= t1][:1]
        pts = [(t0, self._rate_at(t0))] + inside + [(t1, self._rate_at(t1))]
        span = t1 - t0
        acc = [0.0, 0.0, 0.0]
        for (ta, wa), (tb, wb) in zip(pts, pts[1:]):
            h = 0.5 * (tb - ta) / span
            for i in range(3):
                acc[i] += h * (wa[i] + wb[i])
        # the AHRS samples bracketing the interval, those inside it and one before
        chain = before + inside + after
        kink = max((rate_kink(a, b, c) for a, b, c in zip(chain, chain[1:], chain[2:])),
                   default=0.0)
        return tuple(acc), kink

    def evaluate(self, now: float, epoch: EpochInputs) -> CheckStatus:
        ahrs = epoch.ahrs
        if epoch.new_ahrs and ahrs.rates_rad_s is not None and finite3(ahrs.rates_rad_s):
            if self._times and ahrs.time_s < self._times[-1]:
                self._inversion = self._appended
            self._rates.append((ahrs.time_s, tuple(map(float, ahrs.rates_rad_s))))
            self._times.append(ahrs.time_s)
            self._appended += 1
        m = self.buf.mag
        if m is not None and m.time_s != self._last_mag_t:
            self._last_mag_t = m.time_s
            if now - m.time_s <= 0.5:
                self._pending.append((m.time_s, tuple(map(float, m.field_gauss))))
        # a compass sample is judged once an AHRS rate at or after it is there, so
        # the rate over its interval is interpolated, not held (a delay of at most
        # one AHRS interval); one whose rates never come restarts the prediction
        statuses = None
        pending = self._pending
        while pending:
            t, b = pending[0]
            covered = bool(self._rates) and self._rates[-1][0] >= t
            if not covered and now - t <= self.max_gap_s:
                break
            pending.popleft()
            res, sigma = self._step(t, b) if covered else self._restart(t, b)
            # at the sample's own time: a batch released at one epoch (a 1 Hz AHRS, a
            # 10 Hz compass) would otherwise reach the filter with dt = 0 after its first
            statuses = self.residual.update(t, res, (sigma, sigma, sigma),
                                            learn=epoch.suspicious.isdisjoint(self.sources))
        if statuses is None:
            return self.hold(now)
        return self.verdict(now, statuses)

    def _restart(self, t: float, b: Vec) -> Tuple[None, float]:
        self._pred, self._pred_t = b, t  # nothing to compare with yet
        self._pred_lin = self._pred_var = 0.0
        self._pred_interval = None
        return None, 0.0

    def _step(self, t: float, b: Vec) -> Tuple[Optional[Vec], float]:
        """Carry the prediction to the compass sample at ``t``; the residual and the
        σ its interpolated rate costs.

        Between AHRS samples the rate is interpolated linearly; how it really moved
        in between is unknown. The error of that interpolation is bounded by about
        h²|ω̈|/8, with h²|ω̈| read from the rates' kink (:func:`rate_kink`); it is
        taken as the 1σ of the mean-rate error, δω = kink/(4√3) (≈ kink/8 × 1.15).
        A mean-rate error δω over dt turns the field by |B|·δω·dt (eq. 1). Over the
        compass samples of one AHRS interval it is the same error, so it adds up
        linearly in the prediction; those of different AHRS intervals are
        independent and add in quadrature; both decay with the complementary gain
        k. The result is each axis's reported σ: ≈ 0 for an AHRS at the compass's
        rate, large in a roll-in with a 1 Hz ATTITUDE (the real 10 Hz log thinned to
        IMU 2 Hz / ATTITUDE 1 Hz failed the AHRS at 4.7σ without it). Measured on
        that log unthinned (10 Hz compass, 2.5 Hz ATTITUDE; review18): the check's
        max |z| with `mag:bias=20@60` 7.25 without this σ, 6.14 with it, 0.75 with a
        first version that added |B|·|Δω|/2·dt linearly over every sample, 5.26
        with |Δω|/(2√3) in quadrature across intervals (which kept one 'suspect' at
        IMU 4 Hz / ATTITUDE 1 Hz with half this kink factor)."""
        prev_t = self._pred_t
        mean = None
        if prev_t is not None and 0.0 < t - prev_t <= self.max_gap_s:
            mean = self._mean_rate(prev_t, t)
        if mean is None or self._pred is None:
            return self._restart(t, b)
        rate, kink = mean
        dt = t - prev_t
        p = rotate_field(self._pred, rate, dt)
        res = (b[0] - p[0], b[1] - p[1], b[2] - p[2])
        k = dt / (self.tau_s + dt)
        self._pred = (p[0] + k * res[0], p[1] + k * res[1], p[2] + k * res[2])
        self._pred_t = t
        after = self._first_at_or_after(t)  # this AHRS interval's end
        closing = self._rates[after][0] if after is not None else None
        if closing != self._pred_interval:
            self._pred_var += self._pred_lin * self._pred_lin
            self._pred_lin, self._pred_interval = 0.0, closing
        norm_b = math.sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
        self._pred_lin += norm_b * kink * dt / (4.0 * _SQRT3)
        sigma = math.sqrt(self._pred_var + self._pred_lin * self._pred_lin)
        self._pred_lin *= 1.0 - k
        self._pred_var *= (1.0 - k) * (1.0 - k)
        return res, sigma
