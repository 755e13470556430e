"""Attitude voting: pairwise residuals among the AHRS, the companion EKF and every
analytical estimator with a value this epoch, per axis (Kosacki & Tomczyk Figure 1, A/B/C).

The estimators and the sensors each reads come in from the pipeline
(``pipeline.build_components`` passes the frontend's map); an estimator that
publishes its sensors in ``diagnostics["estimators"]`` overrides that map.

All pair-axis residuals live in one :class:`~.residuals.ResidualBank` (three rows per
pair, in the order the pairs first appeared) and are updated in one numpy pass per
epoch, and the per-axis fold is done on the arrays: the same verdicts, bit for bit,
as one ``LearnedResidual`` per axis folded by :func:`~.checkbase.fold`.
"""

from __future__ import annotations

import math
from typing import Dict, List, Mapping, Tuple

import numpy as np

from .checkbase import CheckStatus, EpochInputs
from .geo import wrap_pi
from .models import (COORDINATED, COORDINATED_ESTIMATORS, FIXED_WING_ESTIMATORS,
                     GRAVITY_ESTIMATORS, GRAVITY_REFERENCE)
from .residuals import ResidualBank, ResidualSpec

#: the sensors the companion EKF fuses (its attitude residuals depend on all of
#: them), and the gravity-reference model its roll/pitch correction rests on
EKF_SOURCES = ("ekf", GRAVITY_REFERENCE, "gyro", "accel", "mag", "gps")
AXES = ("roll", "pitch", "yaw")


def axis_of(estimator: str) -> str:
    """The attitude axis an estimator's name gives (``heading_*`` → yaw)."""
    return "yaw" if estimator.startswith("heading") else estimator.split("_", 1)[0]


class AttitudeVote:
    """All ``ahrs~ekf``, ``ahrs~<estimator>``, ``ekf~<estimator>`` residuals."""

    def __init__(self, spec: ResidualSpec, estimator_sensors: Mapping[str, Tuple[str, ...]]):
        self.spec = spec
        self.estimator_sensors = dict(estimator_sensors)
        self.bank = ResidualBank(spec)
        #: pair key -> first of its three bank rows (roll, pitch, yaw), in first-seen order
        self.rows: Dict[str, int] = {}
        self.sources_of: Dict[str, Tuple[str, ...]] = {}
        self._merged_cache: Dict[Tuple[Tuple[str, ...], Tuple[str, ...]], Tuple[str, ...]] = {}

    def evaluate(self, now: float, epoch: EpochInputs) -> Dict[str, CheckStatus]:
        sources = self._sources(epoch)
        names = sorted(sources)
        pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]
                 if a in ("ahrs", "ekf") or b in ("ahrs", "ekf")]
        sus = epoch.suspicious
        keys: List[str] = []
        filled: List[Tuple[int, float, float]] = []  # (row, residual, reported σ)
        frozen: List[int] = []  # first rows of pairs that must not learn
        for a, b in pairs:
            key = f"{a}~{b}"
            keys.append(key)
            src_a, axes_a = sources[a]
            src_b, axes_b = sources[b]
            src = self._merged(src_a, src_b)
            self.sources_of[key] = src
            row = self.rows.get(key)
            if row is None:
                row = self.rows[key] = self.bank.add(len(AXES))
            for i, axis in enumerate(AXES):
                va, vb = axes_a.get(axis), axes_b.get(axis)
                if va is not None and vb is not None:
                    filled.append((row + i, wrap_pi(va[0] - vb[0]), math.hypot(va[1], vb[1])))
            if not sus.isdisjoint(src):
                frozen.append(row)
        n = self.bank.size
        res, sig = np.full(n, math.nan), np.zeros(n)
        learn = np.ones(n, dtype=bool)
        if filled:
            rows, r, s = zip(*filled)
            res[list(rows)] = r
            sig[list(rows)] = s
        for row in frozen:
            learn[row:row + len(AXES)] = False
        st = self.bank.update(now, res, sig, learn)
        seen = set(keys)
        keys += [k for k in self.rows if k not in seen]  # sources that vanished this epoch
        return self._fold(keys, st)

    def _sources(self, epoch: EpochInputs):
        """name -> (sensors it rests on, {axis: (value, σ)}) for this epoch's voters."""
        ahrs, values, diagnostics = epoch.ahrs, epoch.values, epoch.diagnostics
        est_diag = diagnostics.get("estimators") if isinstance(diagnostics, Mapping) else None
        sources: Dict[str, Tuple[Tuple[str, ...], Dict[str, Tuple[float, float]]]] = {}
        if ahrs is not None:
            sources["ahrs"] = (("ahrs",), {"roll": (ahrs.roll_rad, 0.0), "pitch": (ahrs.pitch_rad, 0.0),
                                          "yaw": (ahrs.yaw_rad, 0.0)})
        ekf = {}
        ekf_diag = diagnostics.get("ekf") if isinstance(diagnostics, Mapping) else None
        for axis in AXES:
            v = values.get(f"ekf_{axis}")
            if v is not None and math.isfinite(v):
                ekf[axis] = (v, ekf_sigma(ekf_diag, axis))
        if ekf:
            sources["ekf"] = (EKF_SOURCES, ekf)
        for name, sensors in self.estimator_sensors.items():
            v = values.get(name)
            if v is None or not math.isfinite(v):
                continue
            # an estimate whose model does not hold now is no evidence (issue 14)
            if name in FIXED_WING_ESTIMATORS and not epoch.fixed_wing:
                continue
            coordinated = name in COORDINATED_ESTIMATORS
            if coordinated and not epoch.coordinated:
                continue
            sig, published = estimator_info(est_diag, name)
            own = (name, COORDINATED) if coordinated else \
                (name, GRAVITY_REFERENCE) if name in GRAVITY_ESTIMATORS else (name,)
            sources[name] = (self._merged(own, tuple(published or sensors)),
                             {axis_of(name): (v, sig)})
        return sources

    def _fold(self, keys: List[str], st) -> Dict[str, CheckStatus]:
        """:func:`~.checkbase.fold` of each pair's three axes, on the arrays: an axis
        counts if available or still active; the worst is the first largest |z|
        (an active axis without a residual ranks 1e9)."""
        if not keys:
            return {}
        idx = np.array([self.rows[k] for k in keys])[:, None] + np.arange(len(AXES))
        z, active = st.z[idx], st.active[idx]
        avail = ~np.isnan(z)
        counts = avail | active
        rank = np.where(avail, np.abs(z), np.where(active, 1e9, 0.0))
        worst = np.argmax(np.where(counts, rank, -1.0), axis=1)
        pick = (idx[np.arange(len(keys)), worst])
        any_counts = counts.any(axis=1).tolist()
        ready = (st.ready[idx] & counts).any(axis=1).tolist()
        act = (active & counts).any(axis=1).tolist()
        hard = (st.hard[idx] & counts).any(axis=1).tolist()
        zs, devs, sigmas = (_floats(a[pick]) for a in (st.z, st.residual, st.sigma))
        worst = worst.tolist()
        out: Dict[str, CheckStatus] = {}
        for i, key in enumerate(keys):
            src = self.sources_of.get(key, ())
            if not any_counts[i]:
                out[key] = CheckStatus(key, src, False)
                continue
            out[key] = CheckStatus(key, src, ready[i], act[i], hard[i], zs[i], devs[i],
                                   sigmas[i], "rad", f"{key}.{AXES[worst[i]]}")
        return out

    def _merged(self, a: Tuple[str, ...], b: Tuple[str, ...]) -> Tuple[str, ...]:
        """``a + b`` without repeats, in order; memoised (the same few source tuples
        recur every epoch)."""
        key = (a, b)
        out = self._merged_cache.get(key)
        if out is None:
            out = self._merged_cache[key] = tuple(dict.fromkeys(a + b))
        return out


def _floats(a: np.ndarray) -> list:
    """Python floats, NaN -> None (CheckStatus fields)."""
    return [None if v != v else v for v in a.tolist()]


def ekf_sigma(diag, axis: str) -> float:
    """1-σ of the EKF attitude from its diagnostics, when it publishes one."""
    if not isinstance(diag, Mapping):
        return 0.0
    for key in (f"{axis}_sigma", f"sigma_{axis}", f"{axis}_std"):
        v = diag.get(key)
        if isinstance(v, (int, float)) and math.isfinite(v):
            return float(v)
    sig = diag.get("attitude_sigma_rad") or diag.get("attitude_sigma") or diag.get("sigma")
    if isinstance(sig, Mapping):
        v = sig.get(axis)
        if isinstance(v, (int, float)) and math.isfinite(v):
            return float(v)
    if isinstance(sig, (list, tuple)) and len(sig) == 3:
        v = sig[AXES.index(axis)]
        if isinstance(v, (int, float)) and math.isfinite(v):
            return float(v)
    return 0.0


def estimator_info(diag, name: str):
    """(sigma, sensors) an estimator published, tolerant of the layout."""
    if not isinstance(diag, Mapping):
        return 0.0, None
    entry = diag.get(name)
    if entry is None and isinstance(diag.get("estimates"), Mapping):
        entry = diag["estimates"].get(name)
    sigma, sensors = 0.0, None
    if isinstance(entry, Mapping):
        v = entry.get("sigma_rad", entry.get("sigma"))
        if isinstance(v, (int, float)) and math.isfinite(v):
            sigma = float(v)
        s = entry.get("sensors")
        if isinstance(s, (list, tuple)):
            sensors = tuple(str(x) for x in s)
    elif isinstance(entry, (list, tuple)) and len(entry) == 2:
        v = entry[1]
        if isinstance(v, (int, float)) and math.isfinite(v):
            sigma = float(v)
    return sigma, sensors
