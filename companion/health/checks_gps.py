"""GPS self-consistency: position jumps against dead reckoning, position rate vs Doppler."""

from __future__ import annotations

import math
from typing import Optional, Tuple

import numpy as np

from .buffers import GpsEntry, SampleBuffers
from .checkbase import CheckStatus, CrossCheck, EpochInputs, VectorResidual
from .residuals import ResidualSpec

_trapezoid = getattr(np, "trapezoid", None) or getattr(np, "trapz")


def trapezoid_means(win, span: float) -> Tuple[float, float]:
    """Mean north and east Doppler velocity over ``win`` (GPS history entries):
    ``np.trapezoid(v, t) / span`` bit for bit, without ~20 numpy calls per fix on a
    few entries (issue 15): the same products ``dt·(v[i+1] + v[i]) / 2`` summed as
    numpy sums them (:func:`numpy_sum`)."""
    if len(win) > 129 or any(type(h[4]) is not float or type(h[5]) is not float
                             for h in win):  # beyond the replicated summation: numpy
        t = np.array([h[0] for h in win])
        return (float(_trapezoid(np.array([h[4] for h in win]), t) / span),
                float(_trapezoid(np.array([h[5] for h in win]), t) / span))
    tn, ten = [], []
    prev = win[0]
    for h in win[1:]:
        d = h[0] - prev[0]
        tn.append(d * (h[4] + prev[4]) / 2.0)
        ten.append(d * (h[5] + prev[5]) / 2.0)
        prev = h
    return numpy_sum(tn) / span, numpy_sum(ten) / span


def numpy_sum(x) -> float:
    """``np.sum`` of a list of at most 128 floats, in numpy's order: pairwise
    summation's leaf (below 8 terms one running sum; else eight interleaved
    partial sums, added in pairs, then the remainder in order), added to the
    reduction's identity +0.0 (so an all −0.0 sum is +0.0, as numpy's)."""
    n = len(x)
    if n < 8:
        r = -0.0
        for v in x:
            r += v
        return 0.0 + r
    r0, r1, r2, r3, r4, r5, r6, r7 = x[:8]
    i = 8
    end = n - n % 8
    while i < end:
        r0 += x[i]
        r1 += x[i + 1]
        r2 += x[i + 2]
        r3 += x[i + 3]
        r4 += x[i + 4]
        r5 += x[i + 5]
        r6 += x[i + 6]
        r7 += x[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += x[i]
        i += 1
    return 0.0 + res


class GpsJump(CrossCheck):
    """GPS position − previous fix + trapezoid Doppler velocity·dt; an innovation
    above max(jump_k·σ, jump_min_m) holds a hard finding for ``hold_s``."""

    name, sources, unit = "gps_jump", ("gps",), "m"

    def __init__(self, jump_k: float, jump_min_m: float, hold_s: float):
        super().__init__()
        self.jump_k, self.jump_min_m, self.hold_s = jump_k, jump_min_m, hold_s
        self._until = -math.inf
        self._size = 0.0
        self._innov_var: Optional[float] = None
        #: the latest dead-reckoning innovation (n, e), m (its noise is validated too)
        self.innovation: Optional[Tuple[float, float]] = None

    def on_fix(self, entry: GpsEntry, prev: Optional[GpsEntry]) -> None:
        """Dead-reckon from the previous fix to this one; called on every new fix."""
        t, n, e, vel_n, vel_e = entry[0], entry[1], entry[2], entry[4], entry[5]
        if prev is not None and vel_n is not None and prev[4] is not None and \
                0.0 < t - prev[0] <= 2.0:
            dt = t - prev[0]
            pn = prev[1] + 0.5 * (prev[4] + vel_n) * dt  # dead reckoning (trapezoid)
            pe = prev[2] + 0.5 * (prev[5] + vel_e) * dt
            innov = (n - pn, e - pe)
            size = math.hypot(*innov)
            self.innovation = innov
            sigma = math.sqrt(self._innov_var) if self._innov_var is not None else 1.0
            limit = max(self.jump_k * max(sigma, 0.3), self.jump_min_m)
            if size > limit:
                self._until = t + self.hold_s
                self._size = size
            else:
                v = size * size
                self._innov_var = v if self._innov_var is None else \
                    self._innov_var + 0.02 * (v - self._innov_var)
        else:
            self.innovation = None

    def evaluate(self, now: float, epoch: EpochInputs) -> CheckStatus:
        active = now <= self._until
        sigma = math.sqrt(self._innov_var) if self._innov_var is not None else None
        size = self._size if active else (math.hypot(*self.innovation) if self.innovation else None)
        z = None if sigma is None or size is None else size / max(sigma, 1e-6)
        return CheckStatus(self.name, self.sources, self._innov_var is not None, active, active,
                           z, size, sigma, self.unit,
                           f"position jumped {self._size:.1f} m from dead reckoning" if active else "")


class GpsPosVsVel(CrossCheck):
    """Position rate over 2 s − mean Doppler velocity (velocity scale, position drift)."""

    name, sources, unit = "gps_pos~vel", ("gps",), "m/s"

    def __init__(self, buffers: SampleBuffers, spec: ResidualSpec):
        super().__init__()
        self.buf = buffers
        self.residual = VectorResidual(self.name, ("n", "e"), spec)

    def evaluate(self, now: float, epoch: EpochInputs) -> CheckStatus:
        if not epoch.gps_new:
            return self.hold(now)
        hist = self.buf.gps_hist
        t_last = hist[-1][0]
        win = []
        for h in reversed(hist):  # times rise strictly (add_gps): a tail
            if t_last - h[0] > 2.0:
                break
            if h[4] is not None:
                win.append(h)
        win.reverse()
        res = None
        if len(win) >= 4 and win[-1][0] - win[0][0] >= 1.0:
            span = win[-1][0] - win[0][0]
            mean_vn, mean_ve = trapezoid_means(win, span)
            res = ((win[-1][1] - win[0][1]) / span - mean_vn,
                   (win[-1][2] - win[0][2]) / span - mean_ve)
        st = self.residual.update(now, res, learn=epoch.suspicious.isdisjoint(self.sources))
        return self.verdict(now, st)
