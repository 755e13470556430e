"""A residual between two redundant sources, judged against its own uncertainty.

Every cross-check reduces to ``r = a − b`` (or a wrapped angle difference). The
test statistic is ``z = (r̄ − offset) / σ`` where

* ``r̄`` is ``r`` low-passed with ``filter_tau_s`` (white noise averages out, a
  bias does not);
* ``offset`` is a slowly learned constant part that is *not* a fault (baro vs GPS
  datum, magnetic declination + mounting), learned only while ``|z| < learn_gate``;
  checks with no legitimate offset set ``learn_offset=False``;
* ``σ = max(σ_reported, σ_learned, σ_floor)``: ``σ_reported`` is the root-sum-square
  of the uncertainties the two sources state themselves (EKF covariance, estimator
  error figures), ``σ_learned`` is the RMS spread of the filtered residual learned
  in healthy flight (model mismatch the stated uncertainties do not cover): fast
  during the warm-up, then a slow EWMA (300 s), gated at 3σ. Using the largest keeps
  the threshold honest when a source under-states its own error.

The finding has hysteresis: it becomes active when ``|z| > enter_k`` and clears only
when ``|z| < exit_k`` (``exit_k < enter_k``), so noise at the threshold cannot make
it flap. Nothing is judged before ``warmup_s`` of data (σ must be learned first).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

from ..physics import TWO_PI


@dataclass(frozen=True)
class ResidualSpec:
    """How one residual is judged: thresholds in σ, filter and learning time constants."""

    enter_k: float = 5.0
    exit_k: float = 3.0
    #: |z| above this is a hard inconsistency (fails the isolated sensor at once)
    hard_k: float = 12.0
    filter_tau_s: float = 0.5
    #: σ² learning after warm-up: rises with sigma_up_tau_s, decays with sigma_tau_s.
    #: Both slow: a faster rise (20 s was tried) lets σ grow with a drifting fault
    #: so that z never crosses the threshold (a 1 m/s baro drift stayed at 2.5σ)
    sigma_up_tau_s: float = 300.0
    sigma_tau_s: float = 300.0
    offset_tau_s: float = 120.0
    learn_offset: bool = False
    #: start the learned offset at the first residual (a large legitimate constant,
    #: the Earth field, would otherwise inflate σ through the warm-up)
    offset_from_first: bool = False
    #: σ is learned while |z| < learn_gate, the offset while |z| < offset_gate
    #: (tighter: offsets are slow by nature, and a drift must not be absorbed)
    learn_gate: float = 3.0
    offset_gate: float = 2.5
    sigma_floor: float = 0.0
    warmup_s: float = 20.0
    #: a gap in the residual longer than this restarts its filter
    max_gap_s: float = 2.0
    wrap_angle: bool = False


_isfinite = math.isfinite
_sqrt = math.sqrt
_remainder = math.remainder
_PI = math.pi
_TWO_PI = TWO_PI


@dataclass(slots=True)
class ResidualStatus:
    """One residual's verdict at one update."""

    name: str
    residual: Optional[float]
    sigma: Optional[float]
    z: Optional[float]
    active: bool
    hard: bool
    ready: bool

    def as_dict(self) -> dict:
        return {"residual": self.residual, "sigma": self.sigma, "z": self.z,
                "active": self.active, "hard": self.hard, "ready": self.ready}


class LearnedResidual:
    """State of one residual test."""

    def __init__(self, name: str, spec: ResidualSpec = ResidualSpec()):
        self.name = name
        self.spec = spec
        s = spec
        #: the spec's constants in the order ``update`` unpacks them (σ floor with
        #: the 1e-9 guard folded in; the settling time once warmed; the warm-up
        #: offset time constant)
        self._k = (s.max_gap_s, s.wrap_angle, s.filter_tau_s, s.offset_from_first, s.warmup_s,
                   min(s.warmup_s, 3.0 * s.filter_tau_s + 0.5), s.learn_gate, s.sigma_up_tau_s,
                   s.sigma_tau_s, max(s.sigma_floor, 1e-9), s.learn_offset, s.offset_gate,
                   s.offset_tau_s, min(s.offset_tau_s, 2.0), s.exit_k, s.enter_k, s.hard_k)
        self.reset()

    def reset(self) -> None:
        self._filtered: Optional[float] = None
        self._offset = 0.0
        self._var: Optional[float] = None
        self._time_last: Optional[float] = None
        self._time_first: Optional[float] = None
        self.active = False
        self._warmed = False
        #: the two statuses of an update without a value (shared: never mutated)
        self._idle = (ResidualStatus(self.name, None, None, None, False, False, False),
                      ResidualStatus(self.name, None, None, None, True, False, False))
        self.status = self._idle[0]

    def adopt_learned(self, other: "LearnedResidual") -> bool:
        """Take ``other``'s learned offset and σ (its filter and times stay this one's:
        a monitor replacing another on a new time base, ``carry.py``); False if it has none."""
        if other._var is None:
            return False
        self._offset, self._var, self._warmed = other._offset, other._var, other._warmed
        return True

    @property
    def dormant(self) -> bool:
        """An update without a value would change nothing: its last status was idle
        and inactive, and its filter is already forgotten (a gap restarted it)."""
        return self.status is self._idle[0] and self._filtered is None and \
            self._time_first is None

    def update(self, time_s: float, residual: Optional[float], sigma_reported: float = 0.0,
               learn: bool = True) -> ResidualStatus:
        """Feed one residual (``None`` = not computable now). ``learn=False`` freezes
        the learned offset and σ (an involved sensor is already under suspicion)."""
        # Called ~45 times per epoch: spec fields (one tuple, see __init__) and state
        # live in locals, wrap_pi is inlined (the same float operations in the same
        # order as the straightforward version).
        (max_gap, wrap, tau_f, off_first, warmup, settle_warm, learn_gate, up_tau, down_tau,
         floor, learn_off, off_gate, off_tau, off_tau_warm, exit_k, enter_k, hard_k) = self._k
        last = self._time_last
        if residual is None or not _isfinite(residual):
            # not available: the finding keeps its last verdict until the gap is long
            if last is not None and time_s - last > max_gap:
                self.active = False
                self._filtered = None
                self._time_first = None
            self.status = st = self._idle[self.active]
            return st
        if last is None or time_s - last > max_gap or time_s < last:
            # a gap restarts the filter but keeps what was learned (offset, σ): after
            # the first warm-up only a short settling time, so a fault that starts
            # during a gap (a turn, say) is not learned away as a new "normal"
            self._filtered = None
            self._time_first = time_s
        if last is None:
            dt = 0.0
        else:  # min(max(time_s - last, 0.0), 1.0)
            dt = time_s - last
            dt = 0.0 if dt < 0.0 else (1.0 if dt > 1.0 else dt)
        self._time_last = time_s
        filtered = self._filtered
        if filtered is None:
            filtered = residual
        elif wrap:
            step = _remainder(residual - filtered, _TWO_PI)  # wrap_pi
            if step <= -_PI:
                step += _TWO_PI
            filtered = _remainder(filtered + dt / (tau_f + dt) * step, _TWO_PI)
            if filtered <= -_PI:
                filtered += _TWO_PI
        else:
            filtered += dt / (tau_f + dt) * (residual - filtered)
        self._filtered = filtered
        if off_first and self._var is None:
            self._offset = filtered
        offset = self._offset
        dev = filtered - offset
        if wrap:
            dev = _remainder(dev, _TWO_PI)
            if dev <= -_PI:
                dev += _TWO_PI
        warmed = self._warmed
        first = self._time_first
        ready = first is not None and time_s - first >= (settle_warm if warmed else warmup)
        if ready:
            self._warmed = warmed = True
        warming = not warmed
        var = self._var
        if var is None:
            var = dev * dev
        sigma = max(_sqrt(var), sigma_reported, floor)
        z = dev / sigma
        az = -z if z < 0.0 else z
        # learning: fast during warm-up, then slow, and never on a suspicious residual
        if learn and (warming or az < learn_gate):
            if warming:
                tau_v = 5.0
            else:
                tau_v = up_tau if dev * dev > var else down_tau
            var += dt / (tau_v + dt) * (dev * dev - var)
        self._var = var
        if learn_off and learn and (warming or az < off_gate):
            tau_o = off_tau_warm if warming else off_tau
            offset += dt / (tau_o + dt) * dev
            if wrap:
                offset = _remainder(offset, _TWO_PI)
                if offset <= -_PI:
                    offset += _TWO_PI
            self._offset = offset
        if not ready:
            active = False
        elif self.active:
            active = az >= exit_k
        else:
            active = az > enter_k
        self.active = active
        self.status = st = ResidualStatus(self.name, dev, sigma, z, active, ready and az > hard_k,
                                          ready)
        return st
