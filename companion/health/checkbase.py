"""The shape every cross-check shares: ``check.evaluate(now, epoch) -> CheckStatus``.

A check is one small class (``checks_*.py``) that owns its learned residual(s) and
reads the shared sample buffers (:class:`~.buffers.SampleBuffers`) through the
:class:`EpochInputs` of this epoch. It returns one :class:`CheckStatus` (a vector
residual folds its axes into one), or ``None`` when it does not apply at all (no
second IMU on this vehicle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from .residuals import LearnedResidual, ResidualSpec, ResidualStatus

_isfinite = math.isfinite

#: a check evaluated on new samples only repeats its last verdict this long
HOLD_S = 1.5


@dataclass(slots=True)
class CheckStatus:
    """One cross-check's verdict this epoch (a vector check folds its axes)."""

    name: str
    sources: Tuple[str, ...]
    available: bool
    active: bool = False
    hard: bool = False
    z: Optional[float] = None
    residual: Optional[float] = None
    sigma: Optional[float] = None
    unit: str = ""
    detail: str = ""

    def describe(self) -> str:
        if self.residual is None or self.sigma is None:
            return f"{self.name} inconsistent"
        return (f"{self.name} residual {self.residual:+.3g} {self.unit} "
                f"= {abs(self.z or 0):.1f}σ (σ {self.sigma:.3g} {self.unit})")

    def as_dict(self) -> dict:
        return {"sources": list(self.sources), "available": self.available,
                "active": self.active, "hard": self.hard, "z": _r(self.z),
                "residual": _r(self.residual), "sigma": _r(self.sigma)}


def _r(x):
    return None if x is None else round(float(x), 5)


@dataclass(slots=True)
class EpochInputs:
    """What every check may read at one epoch besides the sample buffers."""

    #: the AHRS attitude sample if younger than 1 s, else None
    ahrs: object
    #: a new AHRS sample arrived since the last epoch
    new_ahrs: bool
    #: a new GPS fix arrived since the last epoch
    gps_new: bool
    #: sources whose learning must freeze (not OK)
    suspicious: frozenset
    values: Mapping[str, Optional[float]]
    diagnostics: Mapping[str, object]
    #: the vehicle flies as a fixed wing (HEARTBEAT; assumed without one)
    fixed_wing: bool = True
    #: the flight is coordinated (no large lateral specific force): models.py
    coordinated: bool = True


class VectorResidual:
    """Per-axis residuals judged together: active if any axis is."""

    def __init__(self, name: str, axes: Sequence[str], spec: ResidualSpec):
        self.name = name
        self.parts = [LearnedResidual(f"{name}.{a}", spec) for a in axes]

    def update(self, t: float, values: Optional[Sequence[Optional[float]]],
               sigmas: Sequence[float] = (), learn: bool = True) -> List[ResidualStatus]:
        if values is None:
            return [part.update(t, None, 0.0, learn) for part in self.parts]
        ns = len(sigmas)
        return [part.update(t, values[i], sigmas[i] if i < ns else 0.0, learn)
                for i, part in enumerate(self.parts)]


def fold(name: str, sources: Tuple[str, ...], statuses: Iterable[ResidualStatus],
         unit: str) -> CheckStatus:
    """Fold per-axis statuses into one verdict named after the worst axis."""
    # one pass (runs ~40 times per epoch); ``worst`` is the first of the largest |z|,
    # as max() would pick
    worst = None
    worst_key = 0.0
    ready = active = hard = False
    for s in statuses:
        if s.residual is None and not s.active:
            continue
        z = s.z
        key = abs(z) if z is not None else (1e9 if s.active else 0)
        if worst is None or key > worst_key:
            worst, worst_key = s, key
        ready = ready or s.ready
        active = active or s.active
        hard = hard or s.hard
    if worst is None:
        return CheckStatus(name, sources, False)
    return CheckStatus(name, sources, ready, active, hard, worst.z, worst.residual, worst.sigma,
                       unit, worst.name)


def fold_one(name: str, sources: Tuple[str, ...], s: ResidualStatus, unit: str) -> CheckStatus:
    """:func:`fold` of a single status (a scalar residual), without the loop."""
    if s.residual is None and not s.active:
        return CheckStatus(name, sources, False)
    return CheckStatus(name, sources, s.ready, s.active, s.hard, s.z, s.residual, s.sigma,
                       unit, s.name)


class CrossCheck:
    """Base of one check: a name, its sources, and the last verdict it may repeat."""

    name: str = ""
    sources: Tuple[str, ...] = ()
    unit: str = ""
    #: the sources as the isolation sees them, when not ``sources``: the aspect of a
    #: sensor the residual can see (``ahrs_rate``: the AHRS's rates, not its
    #: attitude), without a source whose faults it cannot see (``voting.py``)
    isolation_sources: Optional[Tuple[str, ...]] = None
    #: sources a fault of which could fire the residual but too weakly for its quiet
    #: verdict to vouch for them (``voting.isolate``'s ``weak``)
    weak_for: Tuple[str, ...] = ()

    def __init__(self) -> None:
        self._last: Optional[CheckStatus] = None
        self._last_time = 0.0

    def evaluate(self, now: float, epoch: EpochInputs) -> Optional[CheckStatus]:  # pragma: no cover
        raise NotImplementedError

    def keep(self, status: CheckStatus, now: float) -> CheckStatus:
        """Remember a fresh verdict (for :meth:`hold`) and return it."""
        self._last = status
        self._last_time = now
        return status

    def verdict(self, now: float, statuses: Iterable[ResidualStatus]) -> CheckStatus:
        """Fold ``statuses`` into this check's verdict and keep it."""
        status = fold_one(self.name, self.sources, statuses[0], self.unit) \
            if type(statuses) is list and len(statuses) == 1 else \
            fold(self.name, self.sources, statuses, self.unit)
        return self.keep(status, now)

    def hold(self, now: float) -> CheckStatus:
        """No new input this epoch: repeat the verdict of the last evaluation while
        it is younger than ``HOLD_S`` (a silent source ends the verdict)."""
        prev = self._last
        if prev is not None and now - self._last_time <= HOLD_S:
            return prev
        return CheckStatus(self.name, self.sources, False)


# ------------------------------------------------------------------ helpers
def nearest(hist, t: float):
    """Entry of a time-ordered deque of (time, value) closest to ``t`` (searched
    from the newest end, which is where ``t`` almost always is)."""
    best = None
    for item in reversed(hist):
        d = abs(item[0] - t)
        if best is None or d < best[0]:
            best = (d, item)
        elif item[0] < t:
            break
    return best[1] if best else None


def window(hist, t0: float, t1: float):
    """Values of a time-ordered deque of (time, value) with t0 <= time <= t1."""
    out = []
    for ts, x in reversed(hist):
        if ts < t0:
            break
        if ts <= t1:
            out.append(x)
    return out


def finite3(v) -> bool:
    """A 3-vector with every component present and finite."""
    if v is None or len(v) != 3:
        return False
    a, b, c = v
    return a is not None and b is not None and c is not None and \
        _isfinite(a) and _isfinite(b) and _isfinite(c)


_add_reduce = np.add.reduce


def slope(t, y) -> float:
    """Least-squares slope dy/dt (closed form; np.polyfit costs ~20x more)."""
    n = len(t)
    mt = sum(t) / n
    my = sum(y) / n
    # the deviations once, summed from lists (sum() as before, without generators)
    dev = [a - mt for a in t]
    sxx = sum([d ** 2 for d in dev])
    if sxx <= 0.0:
        return 0.0
    return float(sum([d * (b - my) for d, b in zip(dev, y)]) / sxx)


def array_slope(t: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope dy/dt of two arrays (:func:`slope`'s closed form;
    numpy's sums, pairwise, not Python's sequential ones: equal to rounding)."""
    n = t.size
    dt = t - _add_reduce(t) / n  # t.mean(), without its Python wrapper (~3 µs)
    sxx = float(dt @ dt)
    if sxx <= 0.0:
        return 0.0
    return float(dt @ (y - _add_reduce(y) / n)) / sxx


def slope_in_order(t, y) -> float:
    """:func:`slope` of numpy-scalar times ``t`` and plain-float values ``y``, without
    numpy scalar arithmetic (issue 15), bit for bit on any Python: the sums over ``t``
    (numpy scalars, which ``sum()`` adds in order) are taken in order here, the mean of
    ``y`` by the builtin ``sum()`` as before (compensated from Python 3.12 on)."""
    n = len(t)
    acc = 0.0
    for a in t:
        acc += a
    mt = acc / n
    my = sum(y) / n
    sxx = 0.0
    for a in t:
        sxx += (a - mt) ** 2  # libm pow, as numpy's scalar power (not a * a)
    if sxx <= 0.0:
        return 0.0
    sxy = 0.0
    for a, b in zip(t, y):
        sxy += (a - mt) * (b - my)
    return sxy / sxx


def quadratic_coefficient(t, y) -> float:
    """Leading coefficient of the least-squares parabola through ``(t, y)``: what
    ``np.polyfit(t, y, 2)[0]`` gives (rounding aside) at a tenth of the cost. The
    coefficient does not depend on the time origin, so times are centred (then
    the normal equations lose their odd first moment)."""
    n = len(t)
    mt = sum(t) / n
    s2 = s3 = s4 = sy = sty = st2y = 0.0
    for a, b in zip(t, y):
        u = a - mt
        u2 = u * u
        s2 += u2
        s3 += u2 * u
        s4 += u2 * u2
        sy += b
        sty += u * b
        st2y += u2 * b
    # Cramer's rule on [[n, 0, s2], [0, s2, s3], [s2, s3, s4]] c = [sy, sty, st2y]
    det = n * (s2 * s4 - s3 * s3) - s2 * s2 * s2
    if det == 0.0:
        return 0.0
    return (n * (s2 * st2y - s3 * sty) - sy * s2 * s2) / det
