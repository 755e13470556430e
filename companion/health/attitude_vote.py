"""Attitude voting: pairwise residuals among the AHRS, the companion EKF and every
analytical estimator with a value this epoch, per axis (Kosacki & Tomczyk Figure 1, A/B/C).

The estimators and the sensors each reads come in from the pipeline
(``pipeline.build_components`` passes the frontend's map); an estimator that
publishes its sensors in ``diagnostics["estimators"]`` overrides that map.
"""

from __future__ import annotations

import math
from typing import Dict, Mapping, Tuple

from .checkbase import CheckStatus, EpochInputs, VectorResidual, fold
from .geo import wrap_pi
from .models import (COORDINATED, COORDINATED_ESTIMATORS, FIXED_WING_ESTIMATORS,
                     GRAVITY_ESTIMATORS, GRAVITY_REFERENCE)
from .residuals import ResidualSpec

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
        self.residuals: Dict[str, VectorResidual] = {}
        self.sources_of: Dict[str, Tuple[str, ...]] = {}
        self._merged_cache: Dict[Tuple[Tuple[str, ...], Tuple[str, ...]], Tuple[str, ...]] = {}

    def evaluate(self, now: float, epoch: EpochInputs) -> Dict[str, CheckStatus]:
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
        out: Dict[str, CheckStatus] = {}
        names = sorted(sources)
        pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]
                 if a in ("ahrs", "ekf") or b in ("ahrs", "ekf")]
        seen = set()
        sus = epoch.suspicious
        for a, b in pairs:
            key = f"{a}~{b}"
            seen.add(key)
            src_a, axes_a = sources[a]
            src_b, axes_b = sources[b]
            src = self._merged(src_a, src_b)
            self.sources_of[key] = src
            vr = self.residuals.get(key)
            if vr is None:
                vr = self.residuals[key] = VectorResidual(key, AXES, self.spec)
            res, sig = [], []
            for axis in AXES:
                va, vb = axes_a.get(axis), axes_b.get(axis)
                if va is None or vb is None:
                    res.append(None)
                    sig.append(0.0)
                else:
                    res.append(wrap_pi(va[0] - vb[0]))
                    sig.append(math.hypot(va[1], vb[1]))
            st = vr.update(now, res, sig, learn=sus.isdisjoint(src))
            out[key] = fold(key, src, st, "rad")
        for key, vr in self.residuals.items():  # sources that vanished this epoch
            if key not in seen:
                st = vr.update(now, None)
                out[key] = fold(key, self.sources_of.get(key, ()), st, "rad")
        return out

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
