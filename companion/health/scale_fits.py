"""The gyro-scale check's per-axis slope fits of one window, all axes in one array
computation (issue 15).

:class:`~.checks_gyro_scale.GyroScaleVsAhrsRate` fits, per axis, the residual
r = ω_gyro − ω_AHRS on ω_AHRS by weighted least squares, and judges whether the
instrumental variable z_i = ½(ω_{i−1} + ω_{i+1}) vouches for it or replaces it. The
per-axis forms (``_slope_and_error``, ``_instrument_is_strong``, ``_instrument`` in
``checks_gyro_scale.py``) ran ~20 small numpy calls per axis on 3-60-sample
columns. Here the same moments are column sums of the ``(n, 3)`` window, so each
step is one call for the three axes. The sums are taken in another order (a column
sum instead of a dot product): the results agree to a few ulps, not bit for bit
(``tests/test_health_scale_fits.py`` compares both forms on recorded windows).
"""

from __future__ import annotations

import math
from typing import List, Optional, Tuple

import numpy as np

_add_reduce = np.add.reduce
_sqrt = math.sqrt
#: Σw·x̃² at or below this fraction of Σw·x̄² is a rate that did not vary (x̃ is then
#: rounding, ~1e-32 of it): the instrument's correlation with it is rounding too, and
#: decided the strength test by its last bits (round 20); such an axis says nothing
FLAT_SPREAD = 1e-20


def _dev(x: np.ndarray, w: np.ndarray, sw: np.ndarray) -> np.ndarray:
    """Per axis (row), the deviations of ``x`` from its ``w``-weighted mean."""
    return x - (_add_reduce(w * x, 1) / sw)[:, None]


def window_fits(x: np.ndarray, r: np.ndarray, w: np.ndarray, gate: Optional[np.ndarray],
                near: Optional[np.ndarray], min_excitation: float, min_correlation: float
                ) -> List[Optional[Tuple[float, float]]]:
    """(slope, standard error) or None per axis of one window (``(n, 3)`` arrays), as
    the per-axis forms decide it: the least-squares fit where ω varies by
    ``min_excitation`` × the residual spread, kept only where the instrument over the
    ``gate`` rows is strong (``gate`` None: no instrument to vouch); where least
    squares says nothing, the instrumental fit over the ``near`` rows (``near`` None:
    it cannot be formed). The axes become contiguous rows first (a sum along a
    contiguous row is numpy's fast reduction; down a column it is not)."""
    x, r, w = x.T.copy(), r.T.copy(), w.T.copy()
    n = x.shape[1]
    sw = _add_reduce(w, 1)
    mx = _add_reduce(w * x, 1) / sw
    dx, dy = x - mx[:, None], _dev(r, w, sw)
    wdx = w * dx
    sxx = _add_reduce(wdx * dx, 1)
    out: List[Optional[Tuple[float, float]]] = [None, None, None]
    positive = sxx > FLAT_SPREAD * sw * mx * mx
    if positive.all():
        b = _add_reduce(wdx * dy, 1) / sxx
        e = dy - b[:, None] * dx
        see = _add_reduce(w * e * e, 1) / (n - 2)
        ok = (~(sxx < min_excitation ** 2 * see * n)).tolist()
        bl, sel, sxl = b.tolist(), see.tolist(), sxx.tolist()
        for i in range(3):
            if ok[i]:
                out[i] = (bl[i], _sqrt(sel[i] / sxl[i]))
    elif positive.any():  # an axis whose rate did not vary: the axes one by one (rare)
        from .checks_gyro_scale import _slope_and_error
        out = [_slope_and_error(x[i], r[i], w[i], min_excitation) for i in range(3)]
    missing = [f is None for f in out]
    if gate is not None and not all(missing):
        strong = _strong(*_instrument_rows(x, w, gate)[3:], min_correlation)
        out = [f if f is not None and strong[i] else None for i, f in enumerate(out)]
    if near is not None and any(missing):
        wi, dx, dz, szx, szz, sxx_i, level = _instrument_rows(x, w, near)
        strong = _strong(szx, szz, sxx_i, level, min_correlation)
        if any(s and m for s, m in zip(strong, missing)):
            ri = r[:, 1:-1] if near.all() else r[:, 1:-1].take(near.nonzero()[0], 1)
            dy = _dev(ri, wi, _add_reduce(wi, 1))
            with np.errstate(divide="ignore", invalid="ignore"):
                b = _add_reduce(wi * dz * dy, 1) / szx
                e = dy - b[:, None] * dx
                see = _add_reduce(wi * e * e, 1) / (wi.shape[1] - 2)
            bl, sel, szzl, szxl = b.tolist(), see.tolist(), szz.tolist(), szx.tolist()
            for i in range(3):
                if missing[i] and strong[i]:
                    out[i] = (bl[i], _sqrt(sel[i] * szzl[i]) / szxl[i])
    return out


def _instrument_rows(x: np.ndarray, w: np.ndarray, use: np.ndarray):
    """The interior samples ``use`` of a window (axes as rows) with the mean of each
    one's two neighbours as instrument z: (w, x̃, z̃, Σw·z̃x̃, Σw·z̃², Σw·x̃², Σw·x̄²)
    of them."""
    xi, zi, wi = x[:, 1:-1], 0.5 * (x[:, :-2] + x[:, 2:]), w[:, 1:-1]
    if not use.all():  # (a 2-D boolean index costs ~3 µs, take ~1)
        idx = use.nonzero()[0]
        xi, zi, wi = xi.take(idx, 1), zi.take(idx, 1), wi.take(idx, 1)
    sw = _add_reduce(wi, 1)
    mx = _add_reduce(wi * xi, 1) / sw
    dx, dz = xi - mx[:, None], _dev(zi, wi, sw)
    wdz = wi * dz
    return (wi, dx, dz, _add_reduce(wdz * dx, 1), _add_reduce(wdz * dz, 1),
            _add_reduce(wi * dx * dx, 1), sw * mx * mx)


def _strong(szx: np.ndarray, szz: np.ndarray, sxx: np.ndarray, level: np.ndarray,
            min_correlation: float) -> list:
    """Per axis: x varies and the instrument's weighted correlation with it is positive
    and ≥ ``min_correlation`` (``checks_gyro_scale._strong``)."""
    return (~((sxx <= FLAT_SPREAD * level) | (szx <= 0.0) |
              (szx * szx < min_correlation ** 2 * szz * sxx))).tolist()
