"""Running weighted moments of the gyro-scale check's window (issue 15).

:class:`~.checks_gyro_scale.GyroScaleVsAhrsRate` fits, per axis, the residual
r = ω_gyro − ω_AHRS on ω_AHRS over a sliding window of ~40 AHRS samples by
weighted least squares, and the instrumental variable z_i = ½(ω_{i−1} + ω_{i+1})
over the interior samples whose neighbours are close enough (``_slope_and_error``,
``_instrument_is_strong``, ``_instrument``). Rebuilt from the window every epoch,
that was ~20 numpy calls per axis (~60 µs per epoch). The fits need only sums:

* least squares: Σw, Σwx, Σwy, Σwx², Σwxy, Σwy² over the window;
* the instrument: Σw, Σwx, Σwz, Σwx², Σwzx, Σwz² (and Σwy, Σwzy, Σwy², Σwxy for
  its slope) over the interior samples with both gaps ≤ the gate, and ≤ ``near``.

A sample adds its terms when it arrives and takes them away when it leaves; it
joins the interior sets when its right neighbour arrives and leaves them when its
left one leaves. x and y are shifted by references near their means (so the
centred sums lose few digits), and every sum is rebuilt from the samples each
time the window has turned over (rounding of the adds and subtracts does not
accumulate). The centred moments are then Σw·x̃² = Σwx² − (Σwx)²/Σw and so on:
the same fits in another order of operations, equal to rounding, not bit for bit
(``tests/test_health_scale_moments.py`` compares them with the per-axis numpy forms
on every window of recorded flights).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Deque, List, Optional, Tuple

_sqrt = math.sqrt
#: a centred Σw·x̃² at or below this fraction of Σw·x² is a rate that did not vary
#: (its spread is rounding): such an axis gets no fit, where the numpy forms decided
#: it by their last bits
FLAT_SPREAD = 1e-12
#: least-squares sums per axis (Σw, Σwx, Σwy, Σwx², Σwxy, Σwy²) and interior sums
#: (Σw, Σwx, Σwz, Σwx², Σwzx, Σwz², Σwy, Σwzy, Σwy², Σwxy)
_LS, _IN = 6, 10

Fit = Optional[Tuple[float, float]]


class WindowMoments:
    """The window's samples and the running sums its three axes' fits read."""

    def __init__(self, gate_s: float, near_s: float):
        self.gate_s, self.near_s = gate_s, near_s
        #: per sample: [t, x, y, w, interior] (interior: None, or (in gate, in near, z))
        self.rows: Deque[list] = deque()
        self._cx = [0.0, 0.0, 0.0]
        self._cy = [0.0, 0.0, 0.0]
        self._since_rebuild = 0
        self._zero()

    def __len__(self) -> int:
        return len(self.rows)

    def _zero(self) -> None:
        self.ls = [[0.0] * _LS for _ in range(3)]
        self.gate = [[0.0] * _IN for _ in range(3)]
        self.near = [[0.0] * _IN for _ in range(3)]
        self.n_gate = self.n_near = 0

    # -- samples ---------------------------------------------------------------
    def append(self, t: float, x, y, w) -> None:
        """A sample: time, AHRS rate x, residual y and weight w (3 axes each)."""
        rows = self.rows
        row = [t, tuple(x), tuple(y), tuple(w), None]
        rows.append(row)
        self._ls(row, 1.0)
        if len(rows) >= 3:
            self._join(rows[-3], rows[-2], row)
        self._since_rebuild += 1
        if self._since_rebuild >= max(len(rows), 8):
            self.rebuild()

    def popleft(self) -> None:
        rows = self.rows
        row = rows.popleft()
        self._ls(row, -1.0)
        if rows and rows[0][4] is not None:  # the new first sample is no longer interior
            self._interior(rows[0], rows[0][4], -1.0)
            rows[0][4] = None
        if not rows:
            self._zero()
            self._since_rebuild = 0
        elif not _finite_row(row):
            self.rebuild()  # NaN − NaN is NaN: a non-finite sample leaves only by a rebuild

    def _join(self, left: list, mid: list, right: list) -> None:
        gap = max(mid[0] - left[0], right[0] - mid[0])
        in_gate, in_near = gap <= self.gate_s, gap <= self.near_s
        if in_gate or in_near:
            lx, rx = left[1], right[1]
            mid[4] = info = (in_gate, in_near, (0.5 * (lx[0] + rx[0]), 0.5 * (lx[1] + rx[1]),
                                                0.5 * (lx[2] + rx[2])))
            self._interior(mid, info, 1.0)

    def _ls(self, row: list, sign: float) -> None:
        _, x, y, w, _ = row
        for a in range(3):
            s = self.ls[a]
            dx, dy = x[a] - self._cx[a], y[a] - self._cy[a]
            wa = sign * w[a]
            wx, wy = wa * dx, wa * dy
            s[0] += wa
            s[1] += wx
            s[2] += wy
            s[3] += wx * dx
            s[4] += wx * dy
            s[5] += wy * dy

    def _interior(self, row: list, info: tuple, sign: float) -> None:
        in_gate, in_near, z = info
        _, x, y, w, _ = row
        cy = self._cy
        for a in range(3):
            cx = self._cx[a]
            dx, dz, dy = x[a] - cx, z[a] - cx, y[a] - cy[a]
            wa = sign * w[a]
            wx, wz, wy = wa * dx, wa * dz, wa * dy
            wxx, wzx, wzz, wzy, wyy, wxy = wx * dx, wz * dx, wz * dz, wz * dy, wy * dy, wx * dy
            for member, s in ((in_gate, self.gate[a]), (in_near, self.near[a])):
                if member:  # (unrolled: the order of _IN)
                    s[0] += wa
                    s[1] += wx
                    s[2] += wz
                    s[3] += wxx
                    s[4] += wzx
                    s[5] += wzz
                    s[6] += wy
                    s[7] += wzy
                    s[8] += wyy
                    s[9] += wxy
        if in_gate:
            self.n_gate += 1 if sign > 0.0 else -1
        if in_near:
            self.n_near += 1 if sign > 0.0 else -1

    def rebuild(self) -> None:
        """Every sum again from the samples, shifted by the window's mean."""
        rows = self.rows
        self._since_rebuild = 0
        n = len(rows)
        if n:
            self._cx = [sum(r[1][a] for r in rows) / n for a in range(3)]
            self._cy = [sum(r[2][a] for r in rows) / n for a in range(3)]
        self._zero()
        for r in rows:
            self._ls(r, 1.0)
            if r[4] is not None:
                self._interior(r, r[4], 1.0)

    # -- fits ------------------------------------------------------------------
    def fits(self, min_samples: int, min_excitation: float, min_correlation: float
             ) -> List[Fit]:
        """(slope, standard error) or None per axis, decided as the per-axis numpy
        forms do: least squares where x varies by ``min_excitation`` × the residual
        spread, kept only if the gate instrument is strong (when ≥ ``min_samples``
        − 2 interior samples are gated); where least squares says nothing, the
        instrumental fit over the near samples (when ≥ ``min_samples`` − 2)."""
        n = len(self.rows)
        gated = self.n_gate >= min_samples - 2
        with_iv = self.n_near >= min_samples - 2
        k2, c2 = min_excitation ** 2, min_correlation ** 2
        out: List[Fit] = []
        for a in range(3):
            c = self._cx[a]
            fit = _least_squares(self.ls[a], n, k2, c)
            if gated and fit is not None:
                if not _strong(self.gate[a], c2, c):
                    fit = None
            elif with_iv:
                fit = _instrumental(self.near[a], self.n_near, c2, c)
            out.append(fit)
        return out


def _finite_row(row: list) -> bool:
    _, x, y, w, _ = row
    return math.isfinite(row[0]) and all(math.isfinite(v) for v in (*x, *y, *w))


# Centred moments from the sums: Σw·(u − ū)(v − v̄) = Σwuv − Σwu·Σwv / Σw, written
# out in each function (called per axis per epoch); "flat": the centred Σw·x̃² is at
# most FLAT_SPREAD of Σw·x² (x unshifted: Σw·(x' + c)² = Σwx'² + 2c·Σwx' + c²·Σw).

def _least_squares(s, n: int, k2: float, c: float) -> Fit:
    s0, sx, sy, sxx_raw, sxy_raw, syy_raw = s
    if s0 <= 0.0:
        return None
    sxx = sxx_raw - sx * sx / s0
    if sxx <= 0.0 or sxx <= FLAT_SPREAD * (sxx_raw + 2.0 * c * sx + c * c * s0):
        return None
    sxy = sxy_raw - sx * sy / s0
    b = sxy / sxx
    see = max(syy_raw - sy * sy / s0 - b * sxy, 0.0) / (n - 2)
    if sxx < k2 * see * n:
        return None
    return b, _sqrt(see / sxx)


def _strong(s, c2: float, c: float) -> bool:
    """The instrument's weighted correlation with a varying x is positive and ≥ √c2."""
    s0, sx, sz, sxx_raw, szx_raw, szz_raw = s[:6]
    if s0 <= 0.0:
        return False
    sxx = sxx_raw - sx * sx / s0
    if sxx <= 0.0 or sxx <= FLAT_SPREAD * (sxx_raw + 2.0 * c * sx + c * c * s0):
        return False
    szx = szx_raw - sz * sx / s0
    return not (szx <= 0.0 or szx * szx < c2 * (szz_raw - sz * sz / s0) * sxx)


def _instrumental(s, m: int, c2: float, c: float) -> Fit:
    if not _strong(s, c2, c):
        return None
    s0, sx, sz, sxx_raw, szx_raw, szz_raw, sy, szy_raw, syy_raw, sxy_raw = s
    sxx = sxx_raw - sx * sx / s0
    szx = szx_raw - sz * sx / s0
    szz = szz_raw - sz * sz / s0
    b = (szy_raw - sz * sy / s0) / szx
    see = max((syy_raw - sy * sy / s0) - 2.0 * b * (sxy_raw - sx * sy / s0) + b * b * sxx,
              0.0) / (m - 2)
    return b, _sqrt(see * szz) / szx
