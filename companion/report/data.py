"""Reads a replay output folder (estimates.csv, events.jsonl, summary.json) and
works out which columns are estimators and which attitude axis each belongs to.

The set of estimator columns grows as estimators land, so nothing here lists them:
a column is an estimate when ``summary.json`` scores it or when its name says it is
an angle/speed estimate that is not one of the replay's fixed columns. Bad input
(missing files, unparsable cells, broken JSON lines) is counted, never fatal.
"""

from __future__ import annotations

import csv
import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np

log = logging.getLogger(__name__)

#: attitude axes the report plots, with the reference column each is scored against
AXES = ("roll", "pitch", "heading")
REFERENCE_COLUMN = {"roll": "ref_roll_deg", "pitch": "ref_pitch_deg", "heading": "ref_yaw_deg",
                    "track": "ref_track_deg", "groundspeed": "ref_groundspeed_m_s"}
#: the virtual (chosen) output per axis and the label naming its source
VIRTUAL_COLUMN = {"roll": "roll_deg", "pitch": "pitch_deg", "heading": "heading_deg",
                  "track": "track_deg", "groundspeed": "groundspeed_m_s"}
SOURCE_COLUMN = {"roll": "roll_source", "pitch": "pitch_source", "heading": "heading_source"}
#: axes whose values live on a circle (0-360): errors are wrapped, plots are broken at wraps
CIRCULAR = {"heading", "track"}

#: columns that are never estimators
FIXED_COLUMNS = {"time_boot_s", "log_time_s", "roll_deg", "pitch_deg", "heading_deg",
                 "track_deg", "groundspeed_m_s"}
#: pre-filter diagnostics, plotted in their own figure
PREFILTER_PREFIXES = ("accel_bandwidth", "accel_delay", "gyro_bandwidth", "gyro_delay",
                      "accel_raw_", "accel_filt_", "gyro_raw_", "gyro_filt_")

#: name prefix -> axis (longest match wins)
_PREFIX_AXIS = (
    ("ekf_roll", "roll"), ("ekf_pitch", "pitch"), ("ekf_yaw", "heading"),
    ("ekf_heading", "heading"), ("roll_", "roll"), ("pitch_", "pitch"),
    ("heading_", "heading"), ("yaw_", "heading"), ("track_", "track"),
    ("groundspeed_", "groundspeed"),
)
_REFERENCE_AXIS = {"roll": "roll", "pitch": "pitch", "yaw": "heading", "heading": "heading",
                   "track": "track", "groundspeed": "groundspeed"}


@dataclass
class Estimator:
    """One scored estimate column of a replay and the quantity it stands for."""

    column: str
    axis: str  # roll / pitch / heading / track / groundspeed
    unit: str  # "deg" or "m_s"

    @property
    def circular(self) -> bool:
        return self.axis in CIRCULAR


@dataclass
class ReplayOutputs:
    """Everything the report reads from one output folder."""

    out_dir: Path
    numeric: Dict[str, np.ndarray] = field(default_factory=dict)
    labels: Dict[str, List[str]] = field(default_factory=dict)
    events: List[dict] = field(default_factory=list)
    summary: dict = field(default_factory=dict)
    estimators: List[Estimator] = field(default_factory=list)
    problems: List[str] = field(default_factory=list)

    @property
    def time_s(self) -> np.ndarray:
        return self.numeric.get("time_boot_s", np.zeros(0))

    @property
    def rows(self) -> int:
        return len(self.time_s)

    def column(self, name: str) -> Optional[np.ndarray]:
        return self.numeric.get(name)

    def estimators_on(self, axis: str) -> List[Estimator]:
        return [e for e in self.estimators if e.axis == axis]


def _float(cell: str) -> float:
    if cell is None or cell == "":
        return math.nan
    try:
        return float(cell)
    except ValueError:
        return math.nan


def read_estimates(path: Path, problems: List[str]):
    """estimates.csv -> (numeric columns as float arrays with NaN = empty, label columns)."""
    numeric: Dict[str, np.ndarray] = {}
    labels: Dict[str, List[str]] = {}
    if not path.exists():
        problems.append(f"{path.name} missing")
        return numeric, labels
    with path.open(newline="") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if not header:
            problems.append(f"{path.name} empty")
            return numeric, labels
        raw: List[List[str]] = [[] for _ in header]
        short_rows = 0
        for row in reader:
            if len(row) != len(header):
                short_rows += 1
                row = (row + [""] * len(header))[:len(header)]
            for i, cell in enumerate(row):
                raw[i].append(cell)
    if short_rows:
        problems.append(f"{path.name}: {short_rows} rows with a wrong number of cells")
    for name, cells in zip(header, raw):
        values = np.array([_float(c) for c in cells], dtype=float)
        filled = [c for c in cells if c != ""]
        # a column is a label column when its filled cells are not numbers
        if filled and np.isnan(values[[i for i, c in enumerate(cells) if c != ""]]).all():
            labels[name] = cells
        else:
            numeric[name] = values
    return numeric, labels


def read_events(path: Path, problems: List[str]) -> List[dict]:
    events: List[dict] = []
    if not path.exists():
        problems.append(f"{path.name} missing")
        return events
    bad = 0
    with path.open() as handle:
        for line in handle:
            line = line.strip()
            if not line:
                continue
            try:
                event = json.loads(line)
            except json.JSONDecodeError:
                bad += 1
                continue
            if isinstance(event, dict) and isinstance(event.get("time_boot_s"), (int, float)):
                events.append(event)
            else:
                bad += 1
    if bad:
        problems.append(f"{path.name}: {bad} unreadable lines")
    return events


def read_summary(path: Path, problems: List[str]) -> dict:
    if not path.exists():
        problems.append(f"{path.name} missing")
        return {}
    try:
        summary = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        problems.append(f"{path.name} unreadable: {exc}")
        return {}
    return summary if isinstance(summary, dict) else {}


def axis_of(column: str, summary_entry: Optional[dict] = None) -> Optional[str]:
    """Attitude axis of an estimate column: the summary's ``reference``/``axis`` key
    if it gives one, otherwise the column name's prefix."""
    if summary_entry:
        for key in ("axis", "reference", "ref"):
            value = summary_entry.get(key)
            if isinstance(value, str):
                value = value.removeprefix("ref_").removesuffix("_deg")
                if value in _REFERENCE_AXIS:
                    return _REFERENCE_AXIS[value]
    best = None
    for prefix, axis in _PREFIX_AXIS:
        if column.startswith(prefix) and (best is None or len(prefix) > len(best[0])):
            best = (prefix, axis)
    return best[1] if best else None


def _is_candidate(column: str) -> bool:
    if column in FIXED_COLUMNS or column.startswith("ref_") or column.startswith(PREFILTER_PREFIXES):
        return False
    if "health" in column:
        return False
    return column.endswith("_deg") or column.endswith("_m_s")


def discover_estimators(numeric: Dict[str, np.ndarray], summary: dict) -> List[Estimator]:
    """Estimator columns in CSV order, then any only the summary knows about."""
    scored = summary.get("estimators") if isinstance(summary.get("estimators"), dict) else {}
    found: List[Estimator] = []
    names = [c for c in numeric if c not in FIXED_COLUMNS and (c in scored or _is_candidate(c))]
    for column in names:
        axis = axis_of(column, scored.get(column) if isinstance(scored.get(column), dict) else None)
        if axis is None:
            continue
        unit = "m_s" if column.endswith("_m_s") else "deg"
        found.append(Estimator(column, axis, unit))
    return found


def load_outputs(out_dir: Path) -> ReplayOutputs:
    out_dir = Path(out_dir)
    outputs = ReplayOutputs(out_dir)
    outputs.numeric, outputs.labels = read_estimates(out_dir / "estimates.csv", outputs.problems)
    outputs.events = sorted(read_events(out_dir / "events.jsonl", outputs.problems),
                            key=lambda e: e["time_boot_s"])
    outputs.summary = read_summary(out_dir / "summary.json", outputs.problems)
    outputs.estimators = discover_estimators(outputs.numeric, outputs.summary)
    for problem in outputs.problems:
        log.warning("%s: %s", out_dir, problem)
    return outputs


def wrap_deg(values: np.ndarray) -> np.ndarray:
    """Angle difference into [-180, 180)."""
    return (values + 180.0) % 360.0 - 180.0


#: axes measured by GPS: without a ref_ column, the virtual output while its source is
#: GPS is the measurement (Kosacki & Tomczyk scores §2.6 against the GPS track)
GPS_MEASURED = {"track": ("track_deg", "track_source"), "groundspeed": ("groundspeed_m_s", "groundspeed_source")}


def reference_of(outputs: ReplayOutputs, axis: str):
    """(reference values, label) for an axis, or (None, "") when the log has none."""
    name = REFERENCE_COLUMN.get(axis, "")
    ref = outputs.column(name)
    if ref is not None and np.isfinite(ref).any():
        return ref, name
    if axis in GPS_MEASURED:
        column, source = GPS_MEASURED[axis]
        values, labels = outputs.column(column), outputs.labels.get(source)
        if values is not None and labels is not None:
            gps = np.array([label == "gps" for label in labels])
            ref = np.where(gps, values, np.nan)
            if np.isfinite(ref).any():
                return ref, f"{column} while {source}=gps"
    return None, ""


def error_of(outputs: ReplayOutputs, estimator: Estimator):
    """(estimate minus reference per row, NaN where either is empty; reference label),
    or (None, "") when the log has no reference for this axis."""
    ref, label = reference_of(outputs, estimator.axis)
    est = outputs.column(estimator.column)
    if ref is None or est is None:
        return None, ""
    err = est - ref
    return (wrap_deg(err) if estimator.circular else err), label
