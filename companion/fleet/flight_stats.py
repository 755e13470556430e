"""One flight's health figures for the fleet trends: ``summary.json["health_trend"]``.

The replay feeds every output snapshot to :class:`FlightHealthStats`; once a second
(autopilot time) it records what the health monitor and the frontend hold at that
moment, and at the end it reduces that to a few numbers per cross-check, validator
stream and compass calibration — small enough for hundreds of flights in one
``fleet.json``:

* per cross-check (``snap.diagnostics["health_checks"]``): its sources and unit, the
  learned σ (median over the flight and at the end), |z| percentiles (50/95/max)
  and the fraction of samples it was active; ``enter_k`` (from the recorded config)
  is the z at which a check fires, so ``z_p95`` against ``enter_k`` says how close a
  healthy-looking flight came to a fault;
* per validator stream: the learned noise baseline and the ratio of the running
  noise to it (the validator flags ``high_noise`` above ``noise_ratio``);
* the compass calibration in use at the end (hard-iron offset, declination, fitted
  Earth field, model residual);
* AHRS-vs-EKF disagreement: the ``ahrs~ekf`` check's |residual| in degrees.

Reading is defensive: a component without the expected attribute contributes
nothing (counted under ``unavailable``), never an exception in the replay.
"""

from __future__ import annotations

import math
from typing import Dict, List, Optional

import numpy as np

from ..health_types import SENSORS

#: seconds of autopilot time between two recorded samples (cost: ~40 checks and
#: ~12 validator streams read once a second, nothing per epoch)
SAMPLE_EVERY_S = 1.0
SCHEMA = 1


def _round(x: Optional[float], digits: int = 6) -> Optional[float]:
    if x is None or not math.isfinite(x):
        return None
    return round(float(x), digits)


def _percentiles(values: List[float]) -> Dict[str, Optional[float]]:
    if not values:
        return {"p50": None, "p95": None, "max": None}
    arr = np.asarray(values, dtype=float)
    return {"p50": _round(float(np.percentile(arr, 50))), "p95": _round(float(np.percentile(arr, 95))),
            "max": _round(float(arr.max()))}


class _CheckSeries:
    """The samples of one cross-check."""

    __slots__ = ("sources", "unit", "z", "sigma", "residual", "active")

    def __init__(self, sources, unit: str):
        self.sources = tuple(sources)
        self.unit = unit
        self.z: List[float] = []
        self.sigma: List[float] = []
        self.residual: List[float] = []
        self.active = 0

    def add(self, st) -> None:
        for value, out in ((getattr(st, "z", None), self.z), (getattr(st, "sigma", None), self.sigma),
                           (getattr(st, "residual", None), self.residual)):
            if isinstance(value, (int, float)) and math.isfinite(value):
                out.append(abs(value))
        self.active += bool(getattr(st, "active", False))

    def to_json(self) -> dict:
        z = _percentiles(self.z)
        n = len(self.z)
        return {"sources": list(self.sources), "unit": self.unit, "samples": n,
                "sigma_median": _round(float(np.median(self.sigma))) if self.sigma else None,
                "sigma_end": _round(self.sigma[-1]) if self.sigma else None,
                "z_p50": z["p50"], "z_p95": z["p95"], "z_max": z["max"],
                "residual_p95": _percentiles(self.residual)["p95"],
                "active_fraction": _round(self.active / n, 4) if n else None}


class FlightHealthStats:
    """Collects one flight's health figures from the snapshots of a replay."""

    def __init__(self, core=None):
        components = list(getattr(core, "components", None) or ())
        self._monitor = next((c for c in components if getattr(c, "name", "") == "health"), None)
        self._frontend = next((c for c in components if hasattr(c, "mag_cal")), None)
        self._cache = getattr(core, "cache", None)
        self._next_t = -math.inf
        self._checks: Dict[str, _CheckSeries] = {}
        self._noise: Dict[str, Dict[str, List[float]]] = {}
        self.first_log_time_s: Optional[float] = None
        self.samples = 0
        self._noise_ok = True
        self.unavailable: List[str] = []

    def add(self, snap) -> None:
        if self.first_log_time_s is None and math.isfinite(snap.log_time_s):
            self.first_log_time_s = snap.log_time_s
        if snap.time_s < self._next_t:
            return
        self._next_t = snap.time_s + SAMPLE_EVERY_S
        self.samples += 1
        checks = snap.diagnostics.get("health_checks") or {}
        for name, st in checks.items():
            if not getattr(st, "available", False):
                continue
            series = self._checks.get(name)
            if series is None:
                series = self._checks[name] = _CheckSeries(getattr(st, "sources", ()),
                                                           getattr(st, "unit", ""))
            series.add(st)
        try:
            self._add_noise(snap.time_s)
        except (AttributeError, TypeError) as exc:  # a validator API this version does not know
            self.unavailable.append(f"validator noise ({type(exc).__name__})")
            self._noise_ok = False

    def _add_noise(self, now: float) -> None:
        validators = getattr(self._monitor, "validators", None) if self._noise_ok else None
        if not isinstance(validators, dict):
            return
        for sensor, streams in validators.items():
            for stream, validator in streams.items():
                result = validator.check(now)
                rms, base = result.noise_rms, result.noise_baseline
                if rms is None or base is None or not math.isfinite(rms) or not math.isfinite(base):
                    continue
                entry = self._noise.setdefault(f"{sensor}:{stream}", {"ratio": [], "baseline": []})
                entry["baseline"].append(base)
                entry["ratio"].append(rms / base if base > 0 else math.inf)

    def _noise_json(self) -> dict:
        out = {}
        for key in sorted(self._noise):
            entry = self._noise[key]
            ratio = [r for r in entry["ratio"] if math.isfinite(r)]
            p = _percentiles(ratio)
            out[key] = {"sensor": key.split(":", 1)[0], "samples": len(entry["ratio"]),
                        "baseline_median": _round(float(np.median(entry["baseline"]))),
                        "ratio_p50": p["p50"], "ratio_p95": p["p95"], "ratio_max": p["max"]}
        return out

    def _compass_json(self) -> Optional[dict]:
        cal = getattr(self._frontend, "mag_cal", None)
        if cal is None:
            return None
        try:
            x = [float(v) for v in cal.x]
            return {"ready": bool(cal.ready), "learn_time_s": _round(cal.learn_time_s, 3),
                    "offset_gauss": [_round(v) for v in x[3:6]],
                    "offset_norm_gauss": _round(math.sqrt(sum(v * v for v in x[3:6]))),
                    "earth_field_gauss": _round(math.sqrt(sum(v * v for v in x[0:3]))),
                    "declination_deg": _round(math.degrees(cal.declination_rad), 4),
                    "residual_rms_gauss": _round(math.sqrt(max(cal.residual_ms, 0.0)))}
        except (AttributeError, TypeError, ValueError):
            self.unavailable.append("compass calibration")
            return None

    def _ahrs_ekf_json(self) -> Optional[dict]:
        series = self._checks.get("ahrs~ekf")
        if series is None or not series.residual:
            return None
        scale = math.degrees(1.0) if series.unit == "rad" else 1.0
        p = _percentiles(series.residual)
        return {"residual_p50_deg": _round(p["p50"] * scale, 4),
                "residual_p95_deg": _round(p["p95"] * scale, 4),
                "residual_max_deg": _round(p["max"] * scale, 4)}

    def vehicle(self) -> dict:
        v = getattr(self._cache, "vehicle", None)
        return {"sysid": getattr(v, "system_id", None), "mav_type": getattr(v, "mav_type", None),
                "autopilot": getattr(v, "autopilot", None)}

    def to_json(self, health_config=None) -> dict:
        """The ``summary.json["health_trend"]`` entry (thresholds from ``health_config``)."""
        if self._monitor is None:
            self.unavailable.append("health monitor")
        thresholds = {k: _round(getattr(health_config, k, None)) for k in
                      ("enter_k", "exit_k", "hard_k", "noise_ratio")}
        return {"schema": SCHEMA, "sample_every_s": SAMPLE_EVERY_S, "samples": self.samples,
                "log_start_log_time_s": _round(self.first_log_time_s, 6),
                "thresholds": thresholds,
                "checks": {k: self._checks[k].to_json() for k in sorted(self._checks)},
                "noise": self._noise_json(), "compass": self._compass_json(),
                "ahrs_vs_ekf": self._ahrs_ekf_json(),
                "sensors": list(SENSORS), "unavailable": sorted(set(self.unavailable))}
