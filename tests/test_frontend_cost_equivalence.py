"""Issue 15 (front19): the estimators frontend's cheaper paths give the very numbers of
the code they replaced (the former code kept here verbatim as the reference).

* the derivative windows in ``array("d")`` instead of deques, numpy reading them by
  buffer: the same windows, resets, unwrapping and fits;
* :func:`~companion.physics.fit_parabola` split into a time part and a value part, the
  time part shared by windows of the same times (:class:`~.signals.SharedTimes`); since
  front20 (issue 15's tolerance identity) its numpy form (``_NUMPY_MIN_N`` samples and
  more) takes its sums as matrix products, equal within 1e-10 (the loop form exactly);
* the σ scales of a quantity learned in one pass (``SigmaCalibrator.scaled``) = one
  ``learn_factor`` per provider;
* the error correlation's per-quantity pair lists = filtering every pair by quantity.
"""

import math
import random
from collections import deque
from typing import Optional, Sequence, Tuple

import numpy as np
import pytest

from companion.estimators.base import Estimate
from companion.estimators.error_correlation import ErrorCorrelation
from companion.estimators.sigma_scale import SigmaCalibrator
from companion.estimators.signals import SharedTimes, WindowDerivative
from companion.physics import _NUMPY_MIN_N, finite, fit_line, fit_parabola, wrap_pi

_isfinite = math.isfinite


# ------------------------------------------------------------------ the former code
def _former_fit_parabola(ts: Sequence[float], ys: Sequence[float]) -> Optional[Tuple[float, float]]:
    """Least-squares parabola through ``(ts, ys)``: ``(slope at the newest sample,
    its standard error)`` or None when the normal equations are singular."""
    t_ref, y_ref = ts[-1], ys[-1]
    n = len(ts)
    if n >= _NUMPY_MIN_N:
        # the sums of the loop below, vectorised (see _fit_line_np)
        t = np.array(ts) - t_ref
        y = np.array(ys) - y_ref
        t2 = t * t
        sums = (float(t.sum()), float(t2.sum()), float((t2 * t).sum()),
                float((t2 * t2).sum()), float(y.sum()), float(t @ y), float(t2 @ y))
        return _former_solve_parabola(ts, ys, n, *sums, t_ref, y_ref, (t, y))
    s1 = s2 = s3 = s4 = 0.0
    b0 = b1 = b2 = 0.0
    for t, y in zip(ts, ys):
        t -= t_ref
        y -= y_ref
        t2 = t * t
        s1 += t
        s2 += t2
        s3 += t2 * t
        s4 += t2 * t2
        b0 += y
        b1 += t * y
        b2 += t2 * y
    return _former_solve_parabola(ts, ys, n, s1, s2, s3, s4, b0, b1, b2, t_ref, y_ref)


def _former_solve_parabola(ts, ys, n, s1, s2, s3, s4, b0, b1, b2, t_ref, y_ref, arrays=None):
    # Normal equations [[n,s1,s2],[s1,s2,s3],[s2,s3,s4]] c = b; derivative at
    # t_ref is c1. Inverse by cofactors (symmetric 3×3).
    a, b, c, d, e, f = float(n), s1, s2, s2, s3, s4  # [[a,b,c],[b,d,e],[c,e,f]]
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    det = a * c00 + b * c01 + c * c02
    if abs(det) <= 1e-12 * max(1.0, abs(a * d * f)):
        return None
    c11 = a * f - c * c
    c12 = b * c - a * e
    c22 = a * d - b * b
    inv = 1.0 / det
    k0 = (c00 * b0 + c01 * b1 + c02 * b2) * inv
    k1 = (c01 * b0 + c11 * b1 + c12 * b2) * inv
    k2 = (c02 * b0 + c12 * b1 + c22 * b2) * inv
    if arrays is not None:
        t, y = arrays
        r = y - k0 - k1 * t - k2 * t * t
        sse = float(r @ r)
    else:
        sse = 0.0
        for t, y in zip(ts, ys):
            t -= t_ref
            r = (y - y_ref) - k0 - k1 * t - k2 * t * t
            sse += r * r
    var = sse / max(n - 3, 1)
    return k1, math.sqrt(max(var * c11 * inv, 0.0))


class _FormerWindowDerivative:
    """The former deque window, verbatim (docstrings cut)."""

    __slots__ = ("window_s", "order", "min_samples", "max_gap_s", "angle", "_t", "_y",
                 "_last_raw", "_fit", "rejected")

    def __init__(self, window_s: float = 1.0, order: int = 1, min_samples: int = 4,
                 max_gap_s: float = 1.5, angle: bool = False):
        if order not in (1, 2):
            raise ValueError("order must be 1 or 2")
        self.window_s = float(window_s)
        self.order = order
        self.min_samples = max(min_samples, order + 2)
        self.max_gap_s = float(max_gap_s)
        self.angle = angle
        self._t: deque = deque()
        self._y: deque = deque()
        self._last_raw: Optional[float] = None
        self._fit = None
        self.rejected = 0  # non-finite or out-of-order samples (counted, not fatal)

    def reset(self) -> None:
        self._t.clear()
        self._y.clear()
        self._last_raw = None
        self._fit = None

    def add(self, t: float, y: float) -> None:
        if not ((t.__class__ is float and y.__class__ is float and _isfinite(t) and _isfinite(y))
                or (finite(t) and finite(y))):  # (the float case without two calls)
            self.rejected += 1
            return
        ts = self._t
        if ts:
            last_t = ts[-1]
            if t <= last_t:
                if t < last_t - self.max_gap_s:
                    self.reset()  # time jumped back: a reset, start again
                else:
                    self.rejected += 1  # duplicate / reordered sample: ignore
                    return
            elif t - last_t > self.max_gap_s:
                self.reset()
        if self.angle:
            if self._last_raw is None or not self._y:
                value = y
            else:
                value = self._y[-1] + wrap_pi(y - self._last_raw)
            self._last_raw = y
        else:
            value = y
        ys = self._y
        ts.append(t)
        ys.append(value)
        cutoff = t - self.window_s
        while ts[0] < cutoff - 1e-9:
            ts.popleft()
            ys.popleft()
        self._fit = None

    @property
    def last_time(self) -> Optional[float]:
        return self._t[-1] if self._t else None

    @property
    def eval_time(self) -> Optional[float]:
        """The time the derivative of :meth:`rate` belongs to: the window's centroid
        (order 1: a line's slope is the derivative there) or the newest sample (order
        2). ``now − eval_time`` is the rate's lag, which costs ``ψ̈·lag`` while the
        rate changes (at 2 Hz over 1.5 s: ≈ 0.75 s + the newest sample's age)."""
        ts = self._t
        if not ts:
            return None
        return sum(ts) / len(ts) if self.order == 1 else ts[-1]

    def rate(self, now: float, max_age_s: float = 1.0) -> Optional[Tuple[float, float]]:
        """(derivative, standard error), or ``None`` if the window is too thin/old."""
        if not self._t or now - self._t[-1] > max_age_s:
            return None
        n = len(self._t)
        if n < self.min_samples or self._t[-1] - self._t[0] < 0.5 * self.window_s:
            return None
        if self._fit is None:
            fit = fit_line if self.order == 1 else _former_fit_parabola
            self._fit = fit(self._t, self._y)
        return self._fit


# ------------------------------------------------------------------------- tests
def _stream(rng, n, rate_hz, angle=False):
    """Jittered samples with duplicates, reordering, gaps, a jump back and NaN."""
    t, y = 100.0, 0.0
    out = []
    for _ in range(n):
        u = rng.random()
        if u < 0.02:
            t += 2.0  # a gap: reset
        elif u < 0.03:
            t -= 3.0  # time jumped back: reset
        elif u < 0.05:
            pass  # duplicate stamp: rejected
        else:
            t += (1.0 + rng.uniform(-0.3, 0.3)) / rate_hz
        y += rng.gauss(0.0, 0.05) + (0.3 if angle else 0.0)
        value = float("nan") if rng.random() < 0.01 else (y % (2 * math.pi) if angle else y)
        out.append((t, value))
    return out


def _assert_same_fit(got, expected, parabola_n):
    """The former fit's numbers; a parabola of ``_NUMPY_MIN_N`` samples or more within
    1e-10 (front20: its sums as one Gram/matrix product, BLAS order; ~1e-12 seen),
    else exactly."""
    if expected is None or not parabola_n or parabola_n < _NUMPY_MIN_N:
        assert got == expected
    else:
        assert got == pytest.approx(expected, rel=1e-10, abs=1e-15)


@pytest.mark.parametrize("order,angle,rate_hz", [(1, True, 50.0), (2, False, 54.0),
                                                 (2, True, 9.0), (1, False, 4.0), (2, False, 2.5)])
def test_array_window_equals_the_former_deque_window(order, angle, rate_hz):
    rng = random.Random(int(rate_hz * 10) + order)
    new, old = WindowDerivative(1.5, order, angle=angle), _FormerWindowDerivative(1.5, order, angle=angle)
    checked = 0
    for i, (t, y) in enumerate(_stream(rng, 3000, rate_hz, angle)):
        new.add(t, y)
        old.add(t, y)
        if i % 3 == 0:
            _assert_same_fit(new.rate(t + 0.01), old.rate(t + 0.01), order == 2 and len(old._t))
            assert new.eval_time == old.eval_time and new.last_time == old.last_time
            checked += old.rate(t + 0.01) is not None
        if i % 500 == 499:
            new.reset()
            old.reset()
    assert new.rejected == old.rejected > 0
    assert checked > 200  # fits compared, not only the None of a thin window


@pytest.mark.parametrize("n", [4, 5, 14, _NUMPY_MIN_N - 1, _NUMPY_MIN_N, 108, 250])
def test_split_parabola_fit_equals_the_former_fit(n):
    rng = np.random.default_rng(n)
    for _ in range(20):
        ts = list(np.cumsum(rng.uniform(0.01, 0.03, n)) + 1e4)
        ys = list(rng.normal(0.0, 1.0, n) + 0.5 * np.asarray(ts))
        _assert_same_fit(fit_parabola(ts, ys), _former_fit_parabola(ts, ys), n)
    assert fit_parabola([1.0] * n, list(range(n))) is _former_fit_parabola([1.0] * n, list(range(n))) is None


def test_windows_sharing_their_times_get_their_own_fits():
    """TAS/altitude and course/velocity windows of one message: each fit is the one it
    would have alone, also while one of them was reset (different times)."""
    rng = random.Random(7)
    shared = SharedTimes()
    pairs = [(WindowDerivative(2.0, 2, shared=shared), WindowDerivative(2.0, 2)) for _ in range(3)]
    n_fits = 0
    for i in range(2000):
        t = 10.0 + i * 0.02 + rng.uniform(-0.004, 0.004)
        for k, (a, b) in enumerate(pairs):
            if k == 2 and i % 400 == 7:
                a.reset()
                b.reset()
            y = math.sin(0.3 * t + k) + rng.gauss(0.0, 0.01)
            a.add(t, y)
            b.add(t, y)
        for a, b in pairs:
            r = a.rate(t)
            assert r == b.rate(t)
            n_fits += r is not None
    assert n_fits > 5000


def test_sigma_scales_in_one_pass_equal_one_learn_factor_per_provider():
    rng = random.Random(3)
    one, each = SigmaCalibrator(60.0, 10.0), SigmaCalibrator(60.0, 10.0)
    keys = {n: f"roll:{n}" for n in ("a", "b", "c", "ahrs")}
    for i in range(3000):
        t = 0.1 * i + (0.05 if i % 97 == 0 else 0.0)
        truth = math.sin(0.01 * i) * 3.0
        ref = None if 1200 < i < 1500 else truth + rng.gauss(0.0, 0.01)
        cands = {"a": Estimate(truth + rng.gauss(0.0, 0.05), 0.02),
                 "b": None if i % 5 == 0 else Estimate(truth + rng.gauss(0.2, 0.1), 0.1),
                 "c": Estimate(wrap_pi(truth + math.pi + rng.gauss(0.0, 0.1)), 0.3),
                 "ahrs": None if ref is None else Estimate(ref, 0.01)}
        got = one.scaled(t, cands, keys, ref, True)
        want = {n: e if e is None or n == "ahrs" else
                Estimate(e[0], e[1] * each.learn_factor(t, keys[n], e[0], e[1], ref, True))
                for n, e in cands.items()}
        assert got == want and list(got) == list(want)
    assert one.factor("roll:b") == each.factor("roll:b") != 1.0


def test_error_correlation_per_quantity_pairs_equal_filtering_all_pairs():
    """Two quantities learned interleaved: the reference variance of each is the
    minimum over its own pairs, as when every pair was filtered by its quantity."""
    rng = random.Random(5)
    corr = ErrorCorrelation(60.0, 10.0)
    for i in range(1500):
        t = 0.1 * i
        for q in ("roll", "pitch"):
            names = ("ekf", "x", "y") if q == "roll" or i < 700 else ("ekf", "x")
            common = rng.gauss(0.0, 0.01)
            corr.learn(t, q, {n: (common + rng.gauss(0.0, 0.02), 0.02) for n in names}, 0.0)
            pairs = [p for k, p in corr.pairs.items() if k[0] == q]
            longest = max(p.weight for p in pairs)
            same = [p.common_variance() for p in pairs
                    if p.last_t == t and p.weight >= max(corr.min_learn_s, 0.5 * longest)]
            if same:
                assert corr.reference_variance(q) == max(min(same), 0.0)
    assert corr.reference_variance("roll") > 0.0 and corr.rho("roll", "ekf", "x") >= 0.0
