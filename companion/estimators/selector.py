"""Per-quantity provider selection for the virtual-sensor frontend.

Like ArduPilot's AP_AHRS frontend over its backends: for each quantity the first
provider of a configured order (default: paper 000 Table 1, best accuracy first,
the hardware AHRS / GPS first while healthy) that has a value and whose sensors
are usable (``frame.usable``, the health monitor's verdict of the previous epoch)
is chosen. A switch is announced once in ``frame.diagnostics["frontend_switches"]``;
switching back *up* the list waits until the better provider has been valid for
``switch_up_hold_s`` (no flapping on an estimator at its validity edge).

**Voting** (paper 000 Fig. 1's voting, extended from the sensors to the virtual
sensors themselves): a provider whose value disagrees with two other valid
providers that agree with each other is dropped. Two providers a, b agree when
|a − b| ≤ k·√(σa² + σb²) (``vote_k``), so the test is only as good as the σ each
provider reports (calibrated in :mod:`.calibration`). A provider is voted out after
disagreeing for ``vote_hold_s`` and comes back after agreeing again for
``vote_readmit_s``; both are announced once ("roll: ekf voted out (disagrees with
roll_track_rate, roll_yaw_rate)"). With fewer than three valid providers nobody
can be outvoted: the order decides.

**Blending** (``blend``): the chosen provider's value is replaced by the
inverse-variance mean of every valid, not voted-out provider that agrees with it;
the source label stays the provider with the largest weight. The hardware, and a
system (the EKF) in a quantity not listed in ``blend_systems``, is passed through
as is while it is the first valid provider: the inverse-variance mean assumes
independent errors, and the analytical roll/pitch models' errors are slow, shared
(the coordinated-turn assumption of §2.3/§2.4) and partly the EKF's own GNSS
information, so blending them into the EKF measured worse (docs/estimators.md).
A provider whose σ has not been checked against the AHRS stays out of a blend while a
checked one is valid (``blend_checked_only``); members whose errors share a common part
are weighed by their own parts alone (``own_sigma``, :func:`_common_error_weights`).
"""

from __future__ import annotations

import math
from itertools import combinations
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from ..core import EpochFrame
from ..physics import TWO_PI, wrap_2pi, wrap_pi
from .base import Estimate

#: quantities that are not angles (differences are not wrapped)
LINEAR_QUANTITIES = ("groundspeed",)
#: the autopilot's own outputs: passed through as they are while chosen (never blended)
HARDWARE = ("ahrs", "gps")
#: providers that are one system across quantities: voted out in one, out in all
SYSTEMS = ("ekf",)
#: providers fed by the virtual output itself (the compass is levelled with the
#: chosen roll/pitch): they can be voted out but do not vote — their agreement
#: with a wrong output would only echo it
NON_VOTERS = ("roll_mag_heading_rate", "heading_mag")
#: providers that are one measurement (the same GNSS velocity's direction, one minus a
#: learned wind): where it misleads they agree by construction, so such a pair votes a
#: provider out of that quantity only, not a system's roll and pitch with it (bench_alfa_like:
#: 14 m/s wind, fallbacks 20° off); it still votes: without a compass they are the only check
#: on the EKF's heading (review21a F1: a 45° heading bias was never dropped)
SAME_SOURCE = (("heading_gps_wind", "heading_gps_course"),)


def agree(a: Estimate, b: Estimate, k: float, angle: bool = True) -> bool:
    """|a − b| ≤ k·√(σa² + σb²): the two estimates are consistent at k σ."""
    d = a[0] - b[0]  # (value, sigma): indexed, this runs ~50 times per epoch
    if angle:
        d = wrap_pi(d)
    return abs(d) <= k * math.hypot(a[1], b[1])


class ProviderSelector:
    """Chooses one provider per quantity from its ordered list, announcing each switch once."""

    def __init__(self, orders: Mapping[str, Sequence[str]],
                 sensors_of: Mapping[str, Tuple[str, ...]], switch_up_hold_s: float,
                 vote_k: float = 0.0, vote_hold_s: float = 0.5, vote_readmit_s: float = 2.0,
                 blend: bool = False, blend_base: str = "sigma",
                 blend_systems: Sequence[str] = None, correlated: Sequence[str] = (),
                 blend_checked_only: bool = False, same_source: Sequence[Sequence[str]] = ()):
        known = set(sensors_of)
        for quantity, order in orders.items():
            for name in order:
                if name not in known:
                    raise ValueError(f"[estimators] {quantity}_providers: unknown provider "
                                     f"{name!r} (known: {', '.join(sorted(known))})")
        self.orders = {q: tuple(order) for q, order in orders.items()}
        self.sensors_of = dict(sensors_of)
        self.switch_up_hold_s = switch_up_hold_s
        self.current: Dict[str, Optional[str]] = {q: None for q in self.orders}
        self._valid_since: Dict[str, float] = {}
        self._usable_frame = None  # the frame _usable memoises frame.usable for
        self._usable: Dict[str, bool] = {}
        self.switch_count = 0
        self.vote_k, self.vote_hold_s, self.vote_readmit_s = vote_k, vote_hold_s, vote_readmit_s
        self.blend, self.blend_base = blend, blend_base
        #: quantities in which a system (the EKF) is blended with the analytical
        #: providers; elsewhere it is passed through like the hardware (None = all)
        self.blend_systems = None if blend_systems is None else tuple(blend_systems)
        #: providers left out of a blend while a system (the EKF) is valid
        self.correlated = frozenset(correlated)
        #: blend only providers whose σ has been checked (``voters``) while one is valid
        self.blend_checked_only = blend_checked_only
        #: pairs of providers that are one measurement (``SAME_SOURCE``): one vote together
        self.same_source = frozenset(frozenset((a, b)) for group in same_source
                                     for a in group for b in group if a != b)
        #: "quantity:provider" -> since when it disagrees (in) / agrees again (out)
        self._disagree_since: Dict[str, float] = {}
        self._agree_since: Dict[str, float] = {}
        self.voted_out: Dict[str, set] = {q: set() for q in self.orders}
        self.vote_count = 0
        #: "quantity:provider" -> the quantity whose vote dropped it (systems)
        self._out_origin: Dict[str, str] = {}
        self._key_cache: Dict[str, Dict[str, str]] = {}
        self._rank: Dict[str, Dict[str, int]] = {}  # quantity -> provider -> place in its order

    def choose(self, quantity: str, candidates: Mapping[str, Optional[Estimate]],
               frame: EpochFrame, voters=None,
               own_sigma: Optional[Mapping[str, float]] = None,
               correlation=None) -> Optional[Tuple[str, Estimate]]:
        """``(provider, estimate)`` chosen for ``quantity`` this epoch, or ``None``.

        ``voters``: the providers whose σ can be trusted to vote (default: all).
        ``own_sigma``: per provider the part of its σ that is its own, the rest being
        common to all providers listed (:func:`_common_error_weights`).
        ``correlation``: a callable ``names -> {(a, b): ρ} or None``, the learned
        correlation of the providers' errors (:mod:`.error_correlation`), weighed in
        by :func:`_correlated_weights`."""
        now, order = frame.time_s, self.orders[quantity]
        # verdicts are fixed for the epoch: ask frame.usable once per sensor, not per
        # candidate and quantity
        if self._usable_frame is not frame:
            self._usable_frame, self._usable = frame, {}
        usable = self._usable
        valid = {}
        keys = self._keys(quantity)
        for name in order:
            est = candidates.get(name)
            key = keys[name]
            if est is not None and self._sensors_usable(name, usable, frame):
                valid[name] = est
                self._valid_since.setdefault(key, now)
            else:
                self._valid_since.pop(key, None)
        if self.vote_k > 0.0:
            self._vote(quantity, valid, frame, voters)
            for name in self.voted_out[quantity]:
                valid.pop(name, None)
        current = self.current[quantity]
        first = next((n for n in order if n in valid), None)
        if self.blend and first is not None and not self._passed_through(quantity, first):
            members = self._independent(valid)
            if self.blend_checked_only:
                members = _checked(members, voters)
            chosen, estimate = self._blend(quantity, members, current, own_sigma, correlation)
        else:
            chosen = self._by_order(quantity, valid, current, now)
            estimate = valid.get(chosen)
        if chosen != current:
            self.switch_count += 1
            self._announce(frame, f"{quantity}: {current or 'none'} -> {chosen or 'none'}")
            self.current[quantity] = chosen
        if chosen is None:
            return None
        return chosen, estimate

    def _keys(self, quantity: str) -> Dict[str, str]:
        """``{provider: "quantity:provider"}`` (the state keys), built once per quantity."""
        keys = self._key_cache.get(quantity)
        if keys is None:
            keys = self._key_cache[quantity] = {n: f"{quantity}:{n}" for n in self.orders[quantity]}
        return keys

    def _sensors_usable(self, name: str, usable: Dict[str, bool], frame: EpochFrame) -> bool:
        """Every sensor ``name`` needs is usable (verdicts memoised in ``usable``)."""
        for s in self.sensors_of[name]:
            ok = usable.get(s)
            if ok is None:
                ok = usable[s] = frame.usable(s)
            if not ok:
                return False
        return True

    def _independent(self, valid: Mapping[str, Estimate]) -> Mapping[str, Estimate]:
        """``valid`` without the providers that share a valid system's information
        (``correlated``): the inverse-variance mean assumes independent errors."""
        if not self.correlated or not any(n in SYSTEMS for n in valid):
            return valid
        return {n: e for n, e in valid.items() if n not in self.correlated}

    def _passed_through(self, quantity: str, first: str) -> bool:
        """True when the first valid provider is used as is, never blended."""
        if first in HARDWARE:
            return True
        return first in SYSTEMS and self.blend_systems is not None and quantity not in self.blend_systems

    def _by_order(self, quantity: str, valid: Mapping[str, Estimate], current: Optional[str],
                  now: float) -> Optional[str]:
        order = self.orders[quantity]
        rank = self._rank.get(quantity)
        if rank is None:
            rank = self._rank[quantity] = {name: i for i, name in enumerate(order)}
        for name in order:
            if name not in valid:
                continue
            climbing_up = (current is not None and name != current
                           and rank[name] < rank.get(current, len(order)))
            if climbing_up and now - self._valid_since[f"{quantity}:{name}"] < self.switch_up_hold_s:
                if current in valid:
                    continue  # keep the current provider until the better one is settled
            return name
        return None

    def _vote(self, quantity: str, valid: Mapping[str, Estimate], frame: EpochFrame,
              allowed=None) -> None:
        """Update who is voted out of ``quantity`` this epoch (announced once each way)."""
        now, k, out = frame.time_s, self.vote_k, self.voted_out[quantity]
        angle = quantity not in LINEAR_QUANTITIES
        voters = [n for n in valid if n not in NON_VOTERS and (allowed is None or n in allowed)]
        dropped = False  # at most one provider voted out per quantity and epoch
        keys = self._keys(quantity)
        # most epochs every pair agrees (~95 % on the real logs): no pair need be tested
        agreed = _all_agree(valid, k, angle)
        for name in self.orders[quantity]:
            key = keys[name]
            if name not in valid:
                self._disagree_since.pop(key, None)
                self._agree_since.pop(key, None)
                continue  # absent: neither voted out further nor readmitted
            if agreed and name not in out:
                self._disagree_since.pop(key, None)  # (not outvoted: the branch below)
                continue
            others = [n for n in voters if n != name]
            against = [] if agreed else _outvoted_by(name, others, valid, k, angle, self.same_source)
            if name not in out:
                if against:
                    since = self._disagree_since.setdefault(key, now)
                    if now - since >= self.vote_hold_s and not dropped:
                        dropped = True
                        one_source = frozenset(against) in self.same_source
                        self._vote_out(quantity, name, f"disagrees with {', '.join(against)}", frame,
                                       this_quantity_only=one_source)
                else:
                    self._disagree_since.pop(key, None)
            else:
                # back once it agrees with most of the others for vote_readmit_s
                agreeing = len(others) if agreed else sum(
                    1 for n in others if agree(valid[name], valid[n], k, angle))
                origin = self._out_origin.get(key, quantity)
                # a system dropped by another quantity's vote waits for that one
                cleared = origin == quantity or name not in self.voted_out.get(origin, ())
                if cleared and others and not against and 2 * agreeing >= len(others):
                    since = self._agree_since.setdefault(key, now)
                    if now - since >= self.vote_readmit_s:
                        out.discard(name)
                        self._disagree_since.pop(key, None)
                        self._announce(frame, f"{quantity}: {name} readmitted (agrees again)")
                else:
                    self._agree_since.pop(key, None)

    def _vote_out(self, quantity: str, name: str, why: str, frame: EpochFrame,
                  this_quantity_only: bool = False) -> None:
        """Drop ``name`` from ``quantity`` (a system: from every quantity, unless the voters
        are one measurement), announced once."""
        quantities = [quantity] + ([q for q in self.orders if q != quantity and name in self.orders[q]]
                                   if name in SYSTEMS and not this_quantity_only else [])
        for q in quantities:
            if name in self.voted_out[q]:
                continue
            self.voted_out[q].add(name)
            self._out_origin[f"{q}:{name}"] = quantity
            self.vote_count += 1
            self._agree_since.pop(f"{q}:{name}", None)
            self._announce(frame, f"{q}: {name} voted out ({why if q == quantity else 'with ' + quantity})")

    @staticmethod
    def _announce(frame: EpochFrame, message: str) -> None:
        frame.diagnostics.setdefault("frontend_switches", []).append(message)

    def _blend(self, quantity: str, valid: Mapping[str, Estimate], current: Optional[str],
               own_sigma: Optional[Mapping[str, float]] = None, correlation=None):
        """Inverse-variance mean of the providers that agree with the base provider
        (``blend_base``: "order" = the first valid one in the configured order,
        "sigma" = the one with the lowest σ).

        Label: the provider with the largest weight, but the current label is kept
        while it is a member with at least half that weight (no flapping)."""
        angle = quantity not in LINEAR_QUANTITIES
        ranked = sorted((e.sigma, n) for n, e in valid.items() if e.sigma > 0.0)
        if not ranked:
            name = next(iter(valid))
            return name, valid[name]
        base_name = ranked[0][1]
        if self.blend_base == "order":  # the configured preference picks the cluster
            base_name = next(n for n in self.orders[quantity] if n in valid and valid[n].sigma > 0.0)
        base = valid[base_name]
        k = self.vote_k or 3.0
        members = [(n, e) for n, e in valid.items()
                   if e.sigma > 0.0 and (n == base_name or agree(base, e, k, angle))]
        rho = correlation([n for n, _ in members]) if correlation is not None and len(members) > 1 else None
        w = (_correlated_weights(members, own_sigma or {}, rho) if rho
             else _common_error_weights(members, own_sigma or {}))
        # deviations from the base value (wrapped), so 359° and 1° average to 0°
        dev = {n: wrap_pi(e.value - base.value) if angle else e.value - base.value
               for n, e in members}
        total = sum(w.values())
        mean = base.value + sum(w[n] * dev[n] for n in w) / total
        if quantity in ("heading", "track"):
            mean = wrap_2pi(mean)
        label = max(w, key=w.__getitem__)
        if current in w and w[current] >= 0.5 * w[label]:
            label = current
        return label, Estimate(mean, math.sqrt(1.0 / total))


def _common_error_weights(members, own_sigma: Mapping[str, float]) -> Dict[str, float]:
    """Minimum-variance weights w_i (Σw = 1/variance of the mean) when the members
    listed in ``own_sigma`` share a common error: e_i = c + u_i (σ_i² = σ_c² + σ_ui²),
    the others independent.

    The group's best mean weighs its members by 1/σ_ui² alone (c cannot be averaged
    out) and has the variance V_g = σ_c² + 1/Σ(1/σ_ui²); it then enters the mean with
    the independent members like one estimate of variance V_g (the generalised
    least-squares mean for that covariance: Σ = σ_c²·11ᵀ + diag(σ_ui²) on the group,
    diagonal elsewhere; derived, ``test_selector``). σ_c² is taken as the smallest
    σ_i² − σ_ui² in the group (≥ 0). The group: the two headings built from the same
    GNSS velocity (EKF with the circle wind, §2.7), whose own parts are their wind
    errors; the sideslip, gusts and GNSS velocity error are shared (after the AHRS loss
    on the real logs their errors correlate 0.2-0.87); a compass heading, if valid, is
    independent of both. With fewer than two group members: the plain
    inverse-variance weights."""
    group = [(n, e) for n, e in members if own_sigma.get(n, 0.0) > 0.0]
    w = {n: 1.0 / (e.sigma * e.sigma) for n, e in members}
    if len(group) < 2:
        return w
    own = {n: max(min(own_sigma[n], e.sigma), 1e-9) for n, e in group}
    common_var = max(min(e.sigma * e.sigma - own[n] * own[n] for n, e in group), 0.0)
    inner = {n: 1.0 / (own[n] * own[n]) for n in own}
    total = sum(inner.values())
    group_var = common_var + 1.0 / total
    w.update({n: inner[n] / (total * group_var) for n in inner})
    return w


def _model_covariance(members, own_sigma: Mapping[str, float]):
    """The covariance :func:`_common_error_weights` assumes, as a numpy matrix."""
    n = len(members)
    cov = np.zeros((n, n))
    for i, (_, e) in enumerate(members):
        cov[i, i] = e.sigma * e.sigma
    group = [i for i, (name, _) in enumerate(members) if own_sigma.get(name, 0.0) > 0.0]
    if len(group) >= 2:
        own = {i: max(min(own_sigma[members[i][0]], members[i][1].sigma), 1e-9) for i in group}
        common = max(min(members[i][1].sigma ** 2 - own[i] ** 2 for i in group), 0.0)
        for i in group:
            for j in group:
                cov[i, j] = common + (own[i] ** 2 if i == j else 0.0)
    return cov


def _correlated_weights(members, own_sigma: Mapping[str, float],
                        rho: Mapping[Tuple[str, str], float]) -> Dict[str, float]:
    """GLS weights w = Σ⁻¹1 (Σw = 1/variance of the mean) for the model covariance of
    :func:`_common_error_weights` with each pair's covariance raised to at least the
    learned ρ_ab·√(Σ_aa Σ_bb) (:mod:`.error_correlation`).

    A negative weight means the member only adds its error to the others' (two
    members: ρ ≥ σ_1/σ_2). The mean stays a convex combination, as the blend's: the
    weights are the minimum-variance ones under w ≥ 0, i.e. the GLS solve of the subset
    of members whose weights all come out positive with the smallest variance 1/Σw
    (every subset is tried, at most a handful of members — none when the whole set's
    weights are all positive, as greedy dropping did). Dropping the most negative
    member and solving again is not that optimum: with three members correlated with
    each other it dropped the best one (the 5 Hz decimation of the 10 Hz log, heading).
    With one member left: its inverse variance."""
    if len(members) == 2:
        return _correlated_pair_weights(members, own_sigma, rho)
    cov = _model_covariance(members, own_sigma)
    d = np.sqrt(np.diag(cov))
    for i, (a, _) in enumerate(members):
        for j, (b, _) in enumerate(members):
            if i != j:
                cov[i, j] = max(cov[i, j], rho.get((a, b), 0.0) * d[i] * d[j])
    best = None
    n = len(members)
    for size in range(n, 0, -1):
        for keep in combinations(range(n), size):
            try:
                w = np.linalg.solve(cov[np.ix_(keep, keep)], np.ones(size))
            except np.linalg.LinAlgError:
                continue
            if np.all(np.isfinite(w)) and w.min() > 0.0 and (best is None or w.sum() > best[1].sum()):
                best = (keep, w)  # the largest Σw = the smallest variance of the mean
        if best is not None and size == n:
            break  # every weight positive: the unconstrained optimum is the constrained one
    if best is None:
        return _common_error_weights(members, own_sigma)
    return {members[i][0]: float(wi) for i, wi in zip(*best)}


def _correlated_pair_weights(members, own_sigma: Mapping[str, float],
                             rho: Mapping[Tuple[str, str], float]) -> Dict[str, float]:
    """:func:`_correlated_weights` for two members, written out (the common case, every
    slow epoch: Σ⁻¹1 of a 2×2 matrix without numpy)."""
    (n1, e1), (n2, e2) = members
    a, b, c = e1.sigma * e1.sigma, e2.sigma * e2.sigma, 0.0
    if own_sigma.get(n1, 0.0) > 0.0 and own_sigma.get(n2, 0.0) > 0.0:  # one common-error group
        u1 = max(min(own_sigma[n1], e1.sigma), 1e-9) ** 2
        u2 = max(min(own_sigma[n2], e2.sigma), 1e-9) ** 2
        c = max(min(a - u1, b - u2), 0.0)
        a, b = c + u1, c + u2
    c = max(c, rho.get((n1, n2), 0.0) * math.sqrt(a * b))
    det = a * b - c * c
    if det <= 0.0:
        return _common_error_weights(members, own_sigma)
    w1, w2 = (b - c) / det, (a - c) / det
    if min(w1, w2) > 0.0:
        return {n1: w1, n2: w2}
    return {n2: 1.0 / b} if w1 <= w2 else {n1: 1.0 / a}


def _checked(valid: Mapping[str, Estimate], checked) -> Mapping[str, Estimate]:
    """``valid`` without the providers whose σ has not been checked (``checked``: the
    voters; None = all checked), unless none of them is checked.

    The inverse-variance weight is only as good as the σ: a σ never compared with the
    trusted AHRS (learned for less than ``sigma_cal_min_learn_s``, e.g. a wind solved
    just before the loss) is the model's claim, optimistic on the real 2.5 Hz logs, and
    must not outweigh a checked one — the rule voting already follows."""
    if checked is None:
        return valid
    kept = {n: e for n, e in valid.items() if n in checked}
    return kept or valid


def _all_agree(valid: Mapping[str, Estimate], k: float, angle: bool) -> bool:
    """True only if every pair of ``valid`` :func:`agree` s (False: test them one by one).

    Two providers: their pair test. More: with e_i = wrap_pi(v_i − v_0) and
    r_i = k·σ_i/√2, if the intervals [e_i − r_i, e_i + r_i] share a point c, every
    |e_i − e_j| ≤ |e_i − c| + |c − e_j| ≤ k·(σ_i + σ_j)/√2 ≤ k·√(σi² + σj²), and
    |wrap_pi(v_i − v_j)| = |e_i − e_j| while the e_i span less than π: every pair agrees.
    1/√2 is taken as 0.7071067 and the overlap must exceed 1e-9, margins far above the
    rounding of these operations (~1e-15), so the shortcut decides as the pair tests do
    (``test_frontend_batch_equivalence``). A non-finite value or σ returns False."""
    n = len(valid)
    if n < 3:
        if n < 2:
            return True
        a, b = valid.values()
        return agree(a, b, k, angle)
    it = iter(valid.values())
    v0, s0 = next(it)
    r = k * s0 * 0.7071067
    lo, hi = -r, r  # the intersection so far
    e_min = e_max = 0.0
    check = r
    remainder, pi = math.remainder, math.pi
    for v, s in it:
        d = v - v0
        if angle:  # wrap_pi
            d = remainder(d, TWO_PI)
            if d <= -pi:
                d += TWO_PI
        r = k * s * 0.7071067
        if d - r > lo:
            lo = d - r
        if d + r < hi:
            hi = d + r
        if d < e_min:
            e_min = d
        elif d > e_max:
            e_max = d
        check += d + r  # (NaN and inf stay in the sum)
    return math.isfinite(check) and e_max - e_min < 3.0 and lo <= hi - 1e-9


def _outvoted_by(name: str, others: List[str], valid: Mapping[str, Estimate], k: float,
                 angle: bool, same_source=frozenset()) -> List[str]:
    """The pair of agreeing providers ``name`` disagrees with, else []; a pair not in
    ``same_source`` first (a pair that is one measurement only where there is no other)."""
    v0, s0 = valid[name]
    dis = []
    for n in others:  # agree(valid[name], valid[n], k, angle), written out (~40 per epoch)
        v, s = valid[n]
        d = v0 - v
        if angle:  # wrap_pi
            d = math.remainder(d, TWO_PI)
            if d <= -math.pi:
                d += TWO_PI
        if not abs(d) <= k * math.hypot(s0, s):
            dis.append(n)
    one_source = []
    for i, a in enumerate(dis):
        for b in dis[i + 1:]:
            if agree(valid[a], valid[b], k, angle):
                if frozenset((a, b)) not in same_source:
                    return [a, b]
                one_source = one_source or [a, b]
    return one_source
