"""Health trends per vehicle and sensor across flights: ``OUT/fleet.json``.

For every log of a batch (its ``summary.json["health_trend"]`` and
``events.jsonl``), grouped by vehicle and put in time order (the log's first
receive time, then its path), the fleet view lists per flight: the faults per
sensor and their kinds, each cross-check's learned σ and |z| percentiles, the
validators' noise ratios, the compass calibration and the AHRS-vs-EKF disagreement.

**Trend flag.** A figure with a fault threshold — a check's ``z_p95`` against
``enter_k`` (the z at which the check fires), a validator's ``ratio_p95`` against
``noise_ratio`` — is fitted over the vehicle's flights with the Theil–Sen slope
(median of pairwise slopes, robust to one odd flight; ``scipy.stats.theilslopes``
with its 90 % confidence interval). It *trends* when the interval's lower end is
above zero and the fitted line reaches the threshold within ``horizon`` flights
after the last one (or is there already). Trending checks are attributed to a
sensor by the health monitor's own isolation rule (:func:`companion.health.voting.isolate`:
the source common to all trending checks with the fewest quiet ones), so a drifting
pitot flags ``airspeed``, not the GPS and AHRS it is compared with; a noise ratio
belongs to its own sensor.

Vehicle: the folder a log sits in when the batch's logs come from several folders
(one folder per aircraft), else the autopilot's MAVLink system id
(``sysid N``); both when one folder holds several system ids.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np

from ..health_types import SENSORS

log = logging.getLogger(__name__)
FLEET_JSON = "fleet.json"
SCHEMA = 1
#: flights a figure needs before its trend is judged
MIN_FLIGHTS = 4
#: flag when the fitted trend reaches the threshold within this many further flights
HORIZON_FLIGHTS = 10
#: confidence of the Theil-Sen slope interval whose lower end must be above zero
CONFIDENCE = 0.90
DETECTIONS = ("suspect", "failed")


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


#: states that say a sensor delivered data (its first is ``unknown -> ok``)
WITH_DATA = ("ok", "suspect", "failed", "recovering")


def _events(events_path: Path) -> List[dict]:
    try:
        lines = events_path.read_text(errors="replace").splitlines()
    except OSError:
        return []
    out = []
    for line in lines:
        try:
            event = json.loads(line)
        except ValueError:
            continue
        if isinstance(event, dict):
            out.append(event)
    return out


def _faults(events: List[dict]) -> Dict[str, dict]:
    """Per sensor: suspect/failed transitions and the flags behind them."""
    out: Dict[str, dict] = {}
    for event in events:
        if event.get("state") not in DETECTIONS:
            continue
        entry = out.setdefault(str(event.get("sensor")), {"count": 0, "failed": 0, "kinds": []})
        entry["count"] += 1
        entry["failed"] += event.get("state") == "failed"
        flags = event.get("flags") if isinstance(event.get("flags"), list) else []
        entry["kinds"] = sorted(set(entry["kinds"]) | {str(f) for f in flags})
    return dict(sorted(out.items()))


def flight_record(row: dict, out_root: Path) -> dict:
    """One flight's entry of fleet.json from its index row and output folder."""
    out_dir = Path(out_root) / row["out_dir"]
    summary = _read_json(out_dir / "summary.json")
    summary = summary if isinstance(summary, dict) else {}
    trend = summary.get("health_trend") if isinstance(summary.get("health_trend"), dict) else {}
    vehicle = summary.get("vehicle") if isinstance(summary.get("vehicle"), dict) else {}
    checks = trend.get("checks") if isinstance(trend.get("checks"), dict) else {}
    events = _events(out_dir / "events.jsonl")
    return {"log": row["log"], "out_dir": row["out_dir"], "status": row["status"],
            "sysid": vehicle.get("sysid"), "start_log_time_s": trend.get("log_start_log_time_s"),
            "duration_s": row.get("duration_s"), "thresholds": trend.get("thresholds") or {},
            "faults": _faults(events),
            "sensors_with_data": sorted({str(e.get("sensor")) for e in events if e.get("state") in WITH_DATA}),
            "checks": {k: {f: v.get(f) for f in ("sources", "unit", "sigma_median", "sigma_end",
                                                  "z_p50", "z_p95", "z_max", "active_fraction")}
                       for k, v in sorted(checks.items()) if isinstance(v, dict)},
            "noise": trend.get("noise") or {}, "compass": trend.get("compass"),
            "ahrs_vs_ekf": trend.get("ahrs_vs_ekf"), "has_trend_data": bool(trend)}


def vehicle_keys(records: List[dict]) -> List[str]:
    """The vehicle each record belongs to (rule in the module docstring)."""
    folders = [Path(r["log"]).parent.name or "." for r in records]
    several = len(set(folders)) > 1
    ids_in: Dict[str, set] = {}
    for folder, r in zip(folders, records):
        ids_in.setdefault(folder, set()).add(r["sysid"])
    keys = []
    for folder, r in zip(folders, records):
        sysid = f"sysid {r['sysid']}" if r["sysid"] is not None else "sysid ?"
        if not several:
            keys.append(sysid)
        else:
            keys.append(folder if len(ids_in[folder]) == 1 else f"{folder} {sysid}")
    return keys


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def fit_trend(values: List[Optional[float]], threshold: Optional[float],
              horizon: int = HORIZON_FLIGHTS) -> Optional[dict]:
    """Theil–Sen trend of one figure over flights 0..n-1 (None where missing)."""
    pts = [(i, float(v)) for i, v in enumerate(values) if _finite(v)]
    if len(pts) < MIN_FLIGHTS or not _finite(threshold):
        return None
    from scipy.stats import theilslopes

    x = np.array([p[0] for p in pts], dtype=float)
    y = np.array([p[1] for p in pts])
    res = theilslopes(y, x, alpha=CONFIDENCE)
    last = len(values) - 1
    current = float(res.intercept + res.slope * last)
    rising = float(res.low_slope) > 0.0
    to_threshold = 0.0 if current >= threshold else \
        ((threshold - current) / float(res.slope) if res.slope > 0 else math.inf)
    return {"threshold": threshold, "flights": len(pts), "slope_per_flight": round(float(res.slope), 6),
            "slope_low": round(float(res.low_slope), 6), "slope_high": round(float(res.high_slope), 6),
            "fitted_last": round(current, 6),
            "flights_to_threshold": round(to_threshold, 3) if math.isfinite(to_threshold) else None,
            "trending": bool(rising and to_threshold <= horizon)}


def _series(flights: List[dict], kind: str, name: str, field: str) -> List[Optional[float]]:
    return [(f.get(kind) or {}).get(name, {}).get(field) for f in flights]


def _threshold(flights: List[dict], key: str) -> Optional[float]:
    values = [f["thresholds"].get(key) for f in flights if _finite(f["thresholds"].get(key))]
    return values[-1] if values else None


def vehicle_trends(flights: List[dict], horizon: int = HORIZON_FLIGHTS) -> dict:
    """Figures with a threshold, their trend, and the sensors they flag."""
    figures, sources = [], {}
    # a sensor that never delivered data cannot be what a check's trend is about
    present = {s for f in flights for s in f.get("sensors_with_data", ())}
    enter_k, noise_ratio = _threshold(flights, "enter_k"), _threshold(flights, "noise_ratio")
    for name in sorted({c for f in flights for c in f["checks"]}):
        fit = fit_trend(_series(flights, "checks", name, "z_p95"), enter_k, horizon)
        srcs = next(f["checks"][name]["sources"] for f in flights if name in f["checks"])
        sources[name] = tuple(s for s in srcs or () if s not in SENSORS or not present or s in present)
        if fit is not None:
            figures.append(dict(fit, kind="check", name=name, figure="z_p95", sources=list(sources[name])))
    for name in sorted({s for f in flights for s in f["noise"]}):
        fit = fit_trend(_series(flights, "noise", name, "ratio_p95"), noise_ratio, horizon)
        if fit is not None:
            figures.append(dict(fit, kind="noise", name=name, figure="ratio_p95",
                                sources=[name.split(":", 1)[0]]))
    return {"figures": figures, "flags": _flags(figures, sources)}


def _flags(figures: List[dict], sources: Dict[str, tuple]) -> List[dict]:
    from ..health.voting import isolate

    flags: Dict[str, dict] = {}

    def add(sensor: str, fig: dict, why: str) -> None:
        entry = flags.setdefault(sensor, {"sensor": sensor, "evidence": [], "flights_to_threshold": None,
                                          "reason": why})
        entry["evidence"].append(f"{fig['name']} {fig['figure']}")
        left = fig["flights_to_threshold"]
        if left is not None and (entry["flights_to_threshold"] is None or left < entry["flights_to_threshold"]):
            entry["flights_to_threshold"] = left

    for fig in figures:
        if fig["trending"] and fig["kind"] == "noise":
            add(fig["sources"][0], fig, "noise ratio rising towards the validator's threshold")
    trending = [f for f in figures if f["trending"] and f["kind"] == "check"]
    if trending:
        estimates = {s for src in sources.values() for s in src if s not in SENSORS}
        indirect = {n for n, src in sources.items() if estimates & set(src)}
        iso = isolate(sources, [f["name"] for f in trending], list(sources), estimates,
                      indirect=indirect, general=("imu",))
        if iso.sensor in SENSORS:
            for fig in trending:
                add(iso.sensor, fig, iso.reason)
        else:
            flags.setdefault("?", {"sensor": None, "evidence": [f"{f['name']} z_p95" for f in trending],
                                   "flights_to_threshold": min((f["flights_to_threshold"] for f in trending
                                                                if f["flights_to_threshold"] is not None),
                                                               default=None),
                                   "reason": (f"points at the companion's own estimate {iso.sensor}, "
                                              f"not a sensor: {iso.reason}") if iso.sensor
                                   else f"not isolated: {iso.reason}"})
    return [flags[k] for k in sorted(flags, key=str)]


def build_fleet(rows: List[dict], out_root: Path, horizon: int = HORIZON_FLIGHTS) -> dict:
    """The fleet.json document for a batch's index rows."""
    records = [flight_record(r, out_root) for r in rows]
    keys = vehicle_keys(records)
    vehicles: Dict[str, dict] = {}
    for key, rec in zip(keys, records):
        vehicles.setdefault(key, {"flights": []})["flights"].append(rec)
    for v in vehicles.values():
        v["flights"].sort(key=lambda f: (f["start_log_time_s"] if _finite(f["start_log_time_s"]) else math.inf,
                                         f["log"]))
        usable = [f for f in v["flights"] if f["has_trend_data"]]
        v.update(vehicle_trends(usable, horizon))
        v["flagged_sensors"] = sorted({f["sensor"] for f in v["flags"] if f["sensor"]})
    return {"schema": SCHEMA, "min_flights": MIN_FLIGHTS, "horizon_flights": horizon,
            "confidence": CONFIDENCE, "vehicles": dict(sorted(vehicles.items()))}


def write_fleet(rows: List[dict], out_root: Path) -> Path:
    """Write ``OUT/fleet.json`` and ``OUT/fleet.html`` (the page needs the ``report``
    extra's matplotlib; without it only the JSON is written and the log says so)."""
    out_root = Path(out_root)
    fleet = build_fleet(rows, out_root)
    path = out_root / FLEET_JSON
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(fleet, indent=2, sort_keys=True) + "\n")
    tmp.replace(path)
    try:
        from .fleet_html import write_fleet_html
    except ImportError as exc:
        from ..extras import missing_extra

        why = missing_extra(exc)
        if why is None:
            raise
        log.warning("fleet.html not written: %s", why)
        return path
    write_fleet_html(fleet, out_root)
    return path
