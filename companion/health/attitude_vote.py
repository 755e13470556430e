"""Attitude voting: pairwise residuals among the AHRS, the companion EKF and every
analytical estimator with a value this epoch, per axis (Kosacki & Tomczyk Figure 1, A/B/C).

The estimators and the sensors each reads come in from the pipeline
(``pipeline.build_components`` passes the frontend's map); an estimator that
publishes its sensors in ``diagnostics["estimators"]`` overrides that map.
"""

from __future__ import annotations

import math
from typing import Dict, List, Mapping, Optional, Tuple

from .checkbase import CheckStatus, EpochInputs, fold
from ..physics import TWO_PI
from .models import (COORDINATED, COORDINATED_ESTIMATORS, FIXED_WING_ESTIMATORS,
                     GRAVITY_ESTIMATORS, GRAVITY_REFERENCE)
from .residuals import LearnedResidual, ResidualSpec

_isfinite = math.isfinite
_hypot = math.hypot
_remainder = math.remainder
_PI = math.pi
_TWO_PI = TWO_PI

#: the sensors the companion EKF fuses (its attitude residuals depend on all of
#: them), and the gravity-reference model its roll/pitch correction rests on
EKF_SOURCES = ("ekf", GRAVITY_REFERENCE, "gyro", "accel", "mag", "gps")
#: the same in a GNSS outage (the EKF's ``gnss_outage``): the EKF's error then is
#: its own coasting, not the GPS's (issue H4: a 1 s GPS loss in a turn, the EKF's
#: outage error in ahrs~ekf failed the GPS again while it recovered)
EKF_SOURCES_NO_GNSS = tuple(s for s in EKF_SOURCES if s != "gps")
AXES = ("roll", "pitch", "yaw")
#: the per-axis keys an EKF may publish its attitude σ under, in the order tried
_SIGMA_KEYS = {a: (f"{a}_sigma", f"sigma_{a}", f"{a}_std") for a in AXES}
_PER_AXIS_KEYS = frozenset(k for keys in _SIGMA_KEYS.values() for k in keys)


def axis_of(estimator: str) -> str:
    """The attitude axis an estimator's name gives (``heading_*`` → yaw)."""
    return "yaw" if estimator.startswith("heading") else estimator.split("_", 1)[0]


class AttitudeVote:
    """All ``ahrs~ekf``, ``ahrs~<estimator>``, ``ekf~<estimator>`` residuals.

    An estimator gives one axis, so each of its pairs has one residual, created
    the first time both sides have a finite value on it (a residual only ever fed
    ``None`` has the state of a new one and a status ``fold`` skips: creating it
    later changes no verdict); only ``ahrs~ekf`` has three. Of the ~57 per-axis
    residuals of a 3-axis vector per pair, ~20 ever exist (issue 15: the vote was
    the monitor's largest epoch cost)."""

    def __init__(self, spec: ResidualSpec, estimator_sensors: Mapping[str, Tuple[str, ...]]):
        self.spec = spec
        self.estimator_sensors = dict(estimator_sensors)
        #: "a~b" -> its residual per axis (None until the axis first has a value)
        self.residuals: Dict[str, List[Optional[LearnedResidual]]] = {}
        self.sources_of: Dict[str, Tuple[str, ...]] = {}
        self._merged_cache: Dict[Tuple[Tuple[str, ...], Tuple[str, ...]], Tuple[str, ...]] = {}
        #: sorted source names -> their (a, b, "a~b") pairs (the set rarely changes)
        self._pairs_of: Dict[Tuple[str, ...], Tuple[Tuple[str, str, str], ...]] = {}
        #: "a~b" -> (sources of a, of b, merged): the merge is redone only when a
        #: side's sources change (an estimator that publishes its own)
        self._pair_sources: Dict[str, tuple] = {}
        #: "a~b" -> the "unavailable" verdict of a vanished pair whose residuals are
        #: all dormant (reused: verdicts are never mutated)
        self._dormant: Dict[str, CheckStatus] = {}
        #: estimator -> (its axis index, its model pseudo-sources, those + its sensors)
        self._axis_own = {}
        for name, sensors in self.estimator_sensors.items():
            own = (name, COORDINATED) if name in COORDINATED_ESTIMATORS else \
                (name, GRAVITY_REFERENCE) if name in GRAVITY_ESTIMATORS else (name,)
            self._axis_own[name] = (AXES.index(axis_of(name)), own, self._merged(own, sensors))
        #: (name, axis index, merged sources, fixed-wing model, coordinated model) per
        #: estimator, in the map's order (the epoch loop reads these, not the sets)
        self._voters = tuple((name, *self._axis_own[name][::2], name in FIXED_WING_ESTIMATORS,
                              name in COORDINATED_ESTIMATORS) for name in self.estimator_sensors)

    def evaluate(self, now: float, epoch: EpochInputs) -> Dict[str, CheckStatus]:
        ahrs, values, diagnostics = epoch.ahrs, epoch.values, epoch.diagnostics
        is_map = _is_mapping(diagnostics)
        est_diag = diagnostics.get("estimators") if is_map else None
        # name -> (sources, (value or None per axis), (σ per axis))
        sources: Dict[str, tuple] = {}
        if ahrs is not None:
            sources["ahrs"] = (("ahrs",), (ahrs.roll_rad, ahrs.pitch_rad, ahrs.yaw_rad),
                               (0.0, 0.0, 0.0))
        ekf_v = [values.get("ekf_roll"), values.get("ekf_pitch"), values.get("ekf_yaw")]
        any_ekf = False
        for i in range(3):
            v = ekf_v[i]
            if v is not None and _isfinite(v):
                any_ekf = True
            else:
                ekf_v[i] = None
        if any_ekf:
            ekf_d = diagnostics.get("ekf") if is_map else None
            ekf_s = ekf_sigmas(ekf_d)
            outage = type(ekf_d) is dict and ekf_d.get("gnss_outage") is True
            sources["ekf"] = (EKF_SOURCES_NO_GNSS if outage else EKF_SOURCES, ekf_v,
                              tuple(ekf_s[i] if ekf_v[i] is not None else 0.0 for i in range(3)))
        fixed_wing, coordinated_now = epoch.fixed_wing, epoch.coordinated
        axis_own = self._axis_own
        est_dict = type(est_diag) is dict
        for name, i, merged, fw_model, coord_model in self._voters:
            v = values.get(name)
            if v is None or not _isfinite(v):
                continue
            # an estimate whose model does not hold now is no evidence (issue 14)
            if fw_model and not fixed_wing:
                continue
            if coord_model and not coordinated_now:
                continue
            entry = est_diag.get(name) if est_dict else None
            if type(entry) is dict and "sensors" not in entry:
                # the frontend's layout, estimator_info's first branch without calls
                sig = entry["sigma_rad"] if "sigma_rad" in entry else entry.get("sigma")
                sig = float(sig) if isinstance(sig, (int, float)) and _isfinite(sig) else 0.0
                published = None
            else:
                sig, published = estimator_info(est_diag, name)
            vals = [None, None, None]
            sigs = [0.0, 0.0, 0.0]
            vals[i], sigs[i] = v, sig
            sources[name] = (self._merged(axis_own[name][1], tuple(published)) if published
                             else merged, vals, sigs)
        out: Dict[str, CheckStatus] = {}
        names = tuple(sorted(sources))
        pairs = self._pairs_of.get(names)
        if pairs is None:
            pairs = self._pairs_of[names] = self._pairs(names)
        residuals, sources_of, spec = self.residuals, self.sources_of, self.spec
        pair_sources = self._pair_sources
        sus = epoch.suspicious
        # module names as locals: ~20 pairs per epoch read them (issue 15)
        remainder, two_pi, pi, hypot, finite = _remainder, _TWO_PI, _PI, _hypot, _isfinite
        for a, b, key, axes, one in pairs:
            src_a, va, sa = sources[a]
            src_b, vb, sb = sources[b]
            ps = pair_sources.get(key)
            if ps is None or ps[0] is not src_a or ps[1] is not src_b:
                ps = pair_sources[key] = (src_a, src_b, self._merged(src_a, src_b))
                sources_of[key] = ps[2]  # (what it held every epoch: it changes only here)
            src = ps[2]
            parts = residuals.get(key)
            if parts is None:
                parts = residuals[key] = [None, None, None]
            learn = not sus or sus.isdisjoint(src)
            if one < 0:  # all three axes (ahrs~ekf)
                statuses = []
                for i in axes:
                    x, y, part = va[i], vb[i], parts[i]
                    if x is not None and y is not None:
                        r = _remainder(x - y, _TWO_PI)  # wrap_pi, inlined
                        if r <= -_PI:
                            r += _TWO_PI
                        if part is None:
                            if not _isfinite(r):
                                continue  # never fed a value: nothing to judge yet
                            part = parts[i] = LearnedResidual(f"{key}.{AXES[i]}", spec)
                        statuses.append(part.update(now, r, _hypot(sa[i], sb[i]), learn))
                    elif part is not None:
                        statuses.append(part.update(now, None, 0.0, learn))
                out[key] = fold(key, src, statuses, "rad")
                continue
            # one axis (an estimator's): the same steps without the list, fold_one inlined
            x, y, part = va[one], vb[one], parts[one]
            st = None
            if x is not None and y is not None:
                r = remainder(x - y, two_pi)
                if r <= -pi:
                    r += two_pi
                if part is None and finite(r):
                    part = parts[one] = LearnedResidual(f"{key}.{AXES[one]}", spec)
                if part is not None:
                    st = part.update(now, r, hypot(sa[one], sb[one]), learn)
            elif part is not None:
                st = part.update(now, None, 0.0, learn)
            out[key] = CheckStatus(key, src, False) if st is None or \
                (st.residual is None and not st.active) else \
                CheckStatus(key, src, st.ready, st.active, st.hard, st.z, st.residual, st.sigma,
                            "rad", st.name)
        if len(out) < len(residuals):
            dormant = self._dormant
            for key, parts in residuals.items():  # sources that vanished this epoch
                if key not in out:
                    src = sources_of.get(key, ())
                    if all(p is None or p.dormant for p in parts):
                        # an update without a value changes nothing on a dormant
                        # residual, and the fold of idle statuses is "unavailable"
                        st = dormant.get(key)
                        if st is None or st.sources is not src:
                            st = dormant[key] = CheckStatus(key, src, False)
                        out[key] = st
                        continue
                    statuses = [p.update(now, None) for p in parts if p is not None]
                    out[key] = fold(key, src, statuses, "rad")
        return out

    def _pairs(self, names: Tuple[str, ...]) -> Tuple[tuple, ...]:
        """``(a, b, "a~b", axes, one)`` of every pair with the AHRS or the EKF in it;
        ``axes``: the estimator's own axis (an estimator gives one), or all three;
        ``one``: that single axis, or -1."""
        out = []
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                if a in ("ahrs", "ekf") or b in ("ahrs", "ekf"):
                    est = [self._axis_own[x][0] for x in (a, b) if x in self._axis_own]
                    axes = tuple(est) if est else (0, 1, 2)
                    out.append((a, b, f"{a}~{b}", axes, axes[0] if len(axes) == 1 else -1))
        return tuple(out)

    def _merged(self, a: Tuple[str, ...], b: Tuple[str, ...]) -> Tuple[str, ...]:
        """``a + b`` without repeats, in order; memoised (the same few source tuples
        recur every epoch)."""
        key = (a, b)
        out = self._merged_cache.get(key)
        if out is None:
            out = self._merged_cache[key] = tuple(dict.fromkeys(a + b))
        return out


def ekf_sigma(diag, axis: str) -> float:
    """1-σ of the EKF attitude from its diagnostics, when it publishes one."""
    return ekf_sigmas(diag)[AXES.index(axis)]


def ekf_sigmas(diag) -> Tuple[float, float, float]:
    """:func:`ekf_sigma` of every axis (roll, pitch, yaw), the layout looked at once."""
    if not _is_mapping(diag):
        return 0.0, 0.0, 0.0
    sig = diag.get("attitude_sigma_rad") or diag.get("attitude_sigma") or diag.get("sigma")
    if type(sig) is tuple and len(sig) == 3 and type(diag) is dict and \
            _PER_AXIS_KEYS.isdisjoint(diag):
        # the companion EKF's layout: one (roll, pitch, yaw) tuple, no per-axis keys
        return tuple([float(v) if _finite_number(v) else 0.0 for v in sig])
    sig_map = _is_mapping(sig)
    sig_seq = not sig_map and isinstance(sig, (list, tuple)) and len(sig) == 3
    out = []
    for i, axis in enumerate(AXES):
        for key in _SIGMA_KEYS[axis]:
            v = diag.get(key)
            if _finite_number(v):
                out.append(float(v))
                break
        else:
            v = sig.get(axis) if sig_map else sig[i] if sig_seq else None
            out.append(float(v) if _finite_number(v) else 0.0)
    return tuple(out)


def estimator_info(diag, name: str):
    """(sigma, sensors) an estimator published, tolerant of the layout."""
    if not _is_mapping(diag):
        return 0.0, None
    entry = diag.get(name)
    if entry is None and _is_mapping(diag.get("estimates")):
        entry = diag["estimates"].get(name)
    sigma, sensors = 0.0, None
    if _is_mapping(entry):
        v = entry["sigma_rad"] if "sigma_rad" in entry else entry.get("sigma")
        if _finite_number(v):
            sigma = float(v)
        s = entry.get("sensors")
        if isinstance(s, (list, tuple)):
            sensors = tuple(str(x) for x in s)
    elif isinstance(entry, (list, tuple)) and len(entry) == 2:
        v = entry[1]
        if _finite_number(v):
            sigma = float(v)
    return sigma, sensors


def _is_mapping(x) -> bool:
    # a plain dict without the ABC machinery (asked a dozen times per epoch)
    return type(x) is dict or isinstance(x, Mapping)


def _finite_number(v) -> bool:
    return isinstance(v, (int, float)) and _isfinite(v)
