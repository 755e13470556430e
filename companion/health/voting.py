"""Fault isolation by structured residuals: which single source explains what fired.

Paper 000, Figure 1, names three redundancy architectures; each is a special case of
one rule over pairwise residuals (a residual compares two or more sources):

* **A** - three hardware sources: r12, r13, r23. A fault in source 1 fires r12 and
  r13 while r23 stays quiet, so 2-of-3 voting names source 1.
* **B** - two hardware sources plus an analytical estimate E: r12, r1E, r2E. The
  estimate is the third voter, so it arbitrates between the two.
* **C** - one hardware source and the estimate: only r1E. When it fires the estimate
  flags the hardware (the estimate's own inputs are checked elsewhere); the verdict
  names the hardware source but is marked ``arbitrated=False`` (no second opinion).

Rule (single-fault assumption): the candidates are the sources that appear in
*every* active residual; among them, the one with the fewest residuals that are
available but quiet (each such residual is evidence that the source is fine) wins
- direct comparisons first, residuals through an estimator only as a tie-break.
A tie between a hardware source and an estimate goes to the hardware (architecture
C) when nothing else checks either; any other tie is ambiguous and names no source.
A hardware source is never named by residuals through estimates alone while one of
its direct comparisons is quiet.

A residual between ``exit_k`` and ``enter_k`` (``elevated``: not active, not
clearly quiet either) vouches for nobody, and among the candidates those in the
most elevated residuals are kept; nor does a residual vouch for a source it sees
only weakly (``weak``: ``airspeed~gps_wind`` for the AHRS, through cos θ). (A residual names only the sources whose
faults it can see: the AHRS's rate checks name ``ahrs_rate``, not the attitude,
``CrossCheck.isolation_sources``. Issue H3: an AHRS attitude bias that fired
``accel~gps.slow`` (accel, gps, ahrs) named the accelerometer, the AHRS "agreeing"
in four rate checks that cannot see an attitude and in an ``ahrs~ekf`` at 3.9σ.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Iterable, Mapping, Optional, Sequence, Tuple


@dataclass(frozen=True)
class Isolation:
    """The source that explains the active residuals, or None, and why."""

    sensor: Optional[str]
    architecture: str  # "A", "B", "C" or "" when nothing fired
    candidates: Tuple[str, ...]
    active: Tuple[str, ...]
    exonerating: Tuple[str, ...]
    reason: str

    @property
    def isolated(self) -> bool:
        return self.sensor is not None


def architecture_of(sources: Iterable[str], estimates: Iterable[str]) -> str:
    """A: >= 3 hardware sources; B: two hardware + an estimate; C: one hardware + an
    estimate (fewer sources than that cannot be cross-checked)."""
    sources = set(sources)
    est = sources & set(estimates)
    hw = sources - est
    if len(hw) >= 3:
        return "A"
    if len(hw) == 2 and est:
        return "B"
    if len(hw) == 1 and est:
        return "C"
    if len(hw) == 2:
        return "AB"  # two sources, no arbiter: a disagreement cannot be isolated
    return ""


def isolate(residual_sources: Mapping[str, Sequence[str]], active: Iterable[str],
            available: Iterable[str], estimates: Iterable[str] = (),
            indirect: Iterable[str] = (), general: Iterable[str] = (),
            elevated: Iterable[str] = (), weak: Mapping[str, Iterable[str]] = None) -> Isolation:
    """Name the single source that explains the active residuals.

    ``residual_sources``: residual name -> the sources it compares.
    ``active``: residuals over their threshold now. ``available``: residuals that
    could be evaluated now (active ones included). ``estimates``: sources that are
    analytical estimates rather than hardware. ``indirect``: residuals that pass
    through an estimator (which may be insensitive to a fault, e.g. an EKF that
    estimates gyro bias): a quiet one exonerates less than a quiet direct
    comparison, so they only break ties. ``general``: sources implied by more
    specific ones (``imu`` by ``accel``/``gyro``): on a tie the specific one wins.
    ``weak``: residual name -> sources it sees too weakly for a quiet verdict to
    vouch for them. ``elevated``: available residuals between the exit and enter thresholds (no
    evidence either way).
    """
    active = tuple(sorted(set(active)))
    available = set(available) | set(active)
    estimates = set(estimates)
    indirect = set(indirect)
    general = set(general)
    if not active:
        return Isolation(None, "", (), (), (), "no residual over threshold")
    candidate_sets = [set(residual_sources[name]) for name in active]
    candidates = set.intersection(*candidate_sets)
    involved = set().union(*(set(residual_sources[n]) for n in available))
    arch = architecture_of(involved, estimates)
    if not candidates:
        return Isolation(None, arch, (), active, (),
                         f"{', '.join(active)} disagree with no common source (multiple faults?)")

    elevated = set(elevated) - set(active)
    if elevated:
        # a fault that fired one residual raises the others that see it too: of the
        # candidates, those that also explain the most elevated residuals (issue H3:
        # an accelerometer bias fired accel~gps.slow and raised ahrs~pitch_accel and
        # ekf~pitch_accel, both through the accelerometer, neither through the AHRS)
        support = {c: sum(1 for n in elevated if c in residual_sources[n]) for c in candidates}
        most = max(support.values())
        if most > 0:
            candidates = {c for c in candidates if support[c] == most}
    quiet_pool = available - set(active) - elevated
    weak = weak or {}
    evidence_of: Dict[str, Tuple[int, int]] = {}  # evidence() is asked repeatedly per source

    def quiet(src: str) -> Tuple[str, ...]:
        return tuple(sorted(n for n in quiet_pool if src in residual_sources[n]
                            and src not in weak.get(n, ())))

    def evidence(src: str) -> Tuple[int, int]:
        ev = evidence_of.get(src)
        if ev is None:
            q = quiet(src)
            ev = evidence_of[src] = (sum(1 for n in q if n not in indirect),
                                     sum(1 for n in q if n in indirect))
        return ev

    ranked = sorted(candidates, key=lambda c: (evidence(c), c in estimates, c in general, c))
    best = ranked[0]
    tied = [c for c in ranked if evidence(c) == evidence(best)]
    if len(tied) > 1:
        specific = [c for c in tied if c not in general]
        if specific and len(specific) < len(tied):
            tied = specific
        hardware = [c for c in tied if c not in estimates]
        # architecture C: the estimate flags the hardware only when nothing else
        # checks it; if other residuals vouch for the hardware as much as for the
        # estimate (both quiet elsewhere), the disagreement is ambiguous (issue 14:
        # a 2.5 Hz EKF off in an aileron-failure flight must not fail the AHRS)
        if len(hardware) == 1 and len(tied) > 1 and evidence(best) == (0, 0):
            best = hardware[0]
            return Isolation(best, "C", tuple(sorted(candidates)), active, quiet(best),
                             f"{', '.join(active)} over threshold; only the estimate "
                             f"checks {best}, so the estimate flags it")
        if len(tied) > 1:
            return Isolation(None, arch, tuple(sorted(candidates)), active, (),
                             f"{', '.join(active)} over threshold; cannot tell "
                             f"{' / '.join(sorted(tied))} apart")
        best = tied[0]
    if best not in estimates and evidence(best)[0] > 0 and indirect and \
            all(n in indirect for n in active):
        # only residuals through estimates fired, and a direct comparison of the
        # hardware is quiet: the estimates are the likelier culprits (issue 14: a
        # 2.5 Hz EKF yaw divergence plus a coordinated-turn estimate in a turn blamed
        # the gyro while gyro~ahrs_rate agreed)
        return Isolation(None, arch, tuple(sorted(candidates)), active, quiet(best),
                         f"{', '.join(active)} over threshold, all through estimates, "
                         f"while a direct comparison of {best} agrees")
    others = [c for c in candidates if c != best]
    why = f"{', '.join(active)} over threshold and {best} is common to all"
    if others:
        why += f"; {', '.join(sorted(others))} agree elsewhere"
    return Isolation(best, arch, tuple(sorted(candidates)), active, quiet(best), why)


def isolate_with_prior(residual_sources: Mapping[str, Sequence[str]], active: Sequence[str],
                       available: Iterable[str], estimates: Iterable[str],
                       doubted: Sequence[str], indirect: Iterable[str] = (),
                       general: Iterable[str] = (),
                       elevated: Iterable[str] = (), failed: Mapping[str, Iterable[str]] = None,
                       weak: Mapping[str, Iterable[str]] = None) -> Tuple[Isolation, list]:
    """:func:`isolate`, then, if no single source explains every active residual (two
    faults), a second pass with prior knowledge: residuals that involve an
    already-doubted source (``doubted``, in order) stay that source's own, and the
    rest is isolated again.

    A source already failed (``failed``: ``{source: the residuals recorded as its
    failure's cause, or None for any}``) that every active residual involves keeps them
    if they are all among its causes (the single-fault assumption: the known fault
    explains them; issue H3: the AHRS failed for an attitude bias, its
    ``accel~gps.slow`` then made the GPS suspect). A residual it did not fail for is
    judged as usual: a later gyro fault firing ``gyro~ahrs_rate`` is the gyro's, not
    that of an AHRS failed for its attitude (review21c).

    Returns the first-pass :class:`Isolation` and the findings as a list of
    ``(source, residual names, reason)``."""
    kw = dict(indirect=indirect, general=general, elevated=elevated, weak=weak)
    failed = failed or {}
    iso = isolate(residual_sources, active, available, estimates, **kw)
    if active:
        common = set.intersection(*(set(residual_sources[n]) for n in active))
        for s, causes in failed.items():
            if s in common and (causes is None or set(active) <= set(causes)):
                return iso, [(s, list(active), f"{', '.join(sorted(active))} still "
                                                f"inconsistent ({s} failed)")]
    if iso.sensor is not None:
        return iso, [(iso.sensor, list(iso.active), iso.reason)]
    results = []
    rest = list(active)
    for s in doubted:
        mine = [n for n in rest if s in residual_sources[n]]
        if mine:
            results.append((s, mine, f"{', '.join(mine)} still inconsistent"))
            rest = [n for n in rest if n not in mine]
    if rest and len(rest) < len(active):
        iso2 = isolate(residual_sources, rest, available, estimates, **kw)
        if iso2.sensor is not None:
            results.append((iso2.sensor, list(iso2.active), iso2.reason))
    return iso, results


def vote_three(values: Mapping[str, float], tolerance: Mapping[Tuple[str, str], float],
               estimates: Iterable[str] = ()) -> Isolation:
    """Direct form for one quantity measured by several sources: pairwise residuals
    ``|a − b| > tolerance[(a, b)]`` fed to :func:`isolate` (2-of-3 voting in A/B)."""
    names = sorted(values)
    residual_sources: Dict[str, Tuple[str, str]] = {}
    active = []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            key = f"{a}~{b}"
            residual_sources[key] = (a, b)
            tol = tolerance.get((a, b), tolerance.get((b, a)))
            if tol is not None and abs(values[a] - values[b]) > tol:
                active.append(key)
    return isolate(residual_sources, active, residual_sources.keys(), estimates)
