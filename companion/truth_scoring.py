"""Scoring against simulated ground truth, when a replayed log has a
``FLIGHT.truth.csv`` beside it (``companion simulate`` writes one).

The recorded attitude (``ref_*``) is what the autopilot believed; the truth is what
the aircraft did. For simulated flights the summary gets both. Scores are given for
the whole flight and for each injection window (``--inject``), so "how good is the
virtual attitude while the AHRS is lost" is a number, not a plot to squint at.

Edge module: reads CSV files after the replay, never inside the core.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np

#: channel reference axis -> truth column
AXIS_TRUTH = {"roll": "roll_deg", "pitch": "pitch_deg", "yaw": "yaw_deg"}


def truth_path_for(log_path: Path) -> Optional[Path]:
    candidate = Path(log_path).with_suffix(".truth.csv")
    return candidate if candidate.exists() else None


def _truth_column_for(channel) -> Optional[Tuple[str, bool]]:
    """(truth column, is_angle) for a channel, or None if truth says nothing of it."""
    if channel.reference in AXIS_TRUTH:
        return AXIS_TRUTH[channel.reference], True
    if channel.unit == "rad_2pi" and channel.name.startswith("track"):
        return "track_deg", True
    if channel.unit == "m_s" and channel.name.startswith("groundspeed"):
        return "ground_speed_m_s", False
    return None


def _read_columns(path: Path, wanted: Iterable[str]) -> Dict[str, np.ndarray]:
    wanted = list(wanted)
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        header = next(reader)
        index = {name: header.index(name) for name in wanted if name in header}
        cols: Dict[str, List[float]] = {name: [] for name in index}
        for row in reader:
            for name, i in index.items():
                cell = row[i] if i < len(row) else ""
                cols[name].append(float(cell) if cell else math.nan)
    return {name: np.asarray(values, dtype=float) for name, values in cols.items()}


def _stats(err: np.ndarray, present: np.ndarray) -> dict:
    n = int(present.size)
    ok = np.isfinite(err)
    if not ok.any():
        return {"rms": None, "max": None, "availability": round(float(present.mean()), 4) if n else 0.0,
                "scored_rows": 0}
    e = np.abs(err[ok])
    return {"rms": round(float(np.sqrt(np.mean(e * e))), 4), "max": round(float(e.max()), 4),
            "availability": round(float(present.mean()), 4), "scored_rows": int(ok.sum())}


def score_against_truth(estimates_csv: Path, truth_csv: Path, channels: Sequence,
                        windows: Sequence[Tuple[str, float, Optional[float]]] = ()) -> dict:
    """Per-column error statistics against truth (degrees for angles, m/s for speeds).

    ``windows``: (label, start_s, end_s or None) in seconds from the first row.
    """
    from .sim.truth import read_truth_csv, truth_at

    truth = read_truth_csv(truth_csv)
    scored = [(c, *_truth_column_for(c)) for c in channels if _truth_column_for(c)]
    scored = [(c, col, is_angle) for c, col, is_angle in scored if col in truth]
    est = _read_columns(estimates_csv, ["time_boot_s"] + [c.column for c, _, _ in scored])
    t = est.get("time_boot_s")
    if t is None or t.size == 0:
        return {}
    t_rel = t - t[0]
    masks = [("flight", np.ones_like(t, dtype=bool))]
    for label, start, end in windows:
        masks.append((label, (t_rel >= start) & (t_rel < (np.inf if end is None else end))))
    out: Dict[str, dict] = {}
    for channel, truth_col, is_angle in scored:
        values = est[channel.column]
        ref = truth_at(truth, t, truth_col)
        err = values - ref
        if is_angle:
            err = (err + 180.0) % 360.0 - 180.0
        entry = {"unit": "deg" if is_angle else "m_s", "truth": truth_col}
        for label, mask in masks:
            if mask.any():
                entry[label] = _stats(err[mask], np.isfinite(values[mask]))
        out[channel.column] = entry
    return out
