"""Replay outputs: ``estimates.csv``, ``events.jsonl`` and the accuracy scoring in
``summary.json`` (public formats, see README "Replay outputs").

* Rows are written line-complete and flushed, so a run that is killed leaves a
  valid prefix, never half a line.
* ``ref_*`` columns are the autopilot's *recorded* attitude (before injection),
  linearly interpolated to the row time between the two bracketing recorded
  samples when they are at most ``REF_MAX_GAP_S`` apart; otherwise empty. To
  interpolate, rows wait (in a small queue) until the next recorded sample.
* ``ref_track_deg`` / ``ref_groundspeed_m_s`` are the recorded GPS course and ground
  speed (primary receiver, before injection), interpolated the same way: the reference
  for the track and ground-speed estimators (Kosacki & Tomczyk §2.6), which stand in for a lost
  GPS.
* Errors are wrapped to (-180, 180] degrees before scoring; speeds are scored in m/s
  (``rms_m_s``, ``max_m_s``).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections import deque
from pathlib import Path
from typing import Deque, Dict, List, Optional, Sequence, Tuple

from .channels import UNIT_SUFFIX, VIRTUAL_CHANNELS, ChannelRegistry
from .core import Snapshot
from .health_types import SENSORS, HealthEvent
from .physics import wrap_pi
from .samples import AttitudeSample, GpsSample

REF_MAX_GAP_S = 1.0
#: how long (autopilot time) a row waits for the next reference sample
REF_WAIT_S = 1.5
REF_AXES = ("roll", "pitch", "yaw")
VIRTUAL = tuple(c.name for c in VIRTUAL_CHANNELS)
TWO_PI = 2.0 * math.pi


def _fmt(value: Optional[float]) -> str:
    # an empty cell is "not available": a NaN from the log (a DataFlash GPS course of
    # NaN, found by test_fuzz_logs) must not reach the CSV as "nan"
    if value is None or not math.isfinite(value):
        return ""
    return f"{value:.6g}" if abs(value) < 1e5 else f"{value:.3f}"


#: ``Channel.to_edge``'s wrapping of an angle: none, into [0, 360), into [-180, 180)
_NO_WRAP, _WRAP_360, _WRAP_180 = 0, 1, 2


def _edge_cell(channel) -> tuple:
    """(name, factor, wrap) of a CSV cell: ``Channel.to_edge`` resolved once per column
    (``test_outputs_cells.py`` checks the cells against it)."""
    wrap = _WRAP_360 if channel.unit == "rad_2pi" else _WRAP_180 if channel.unit == "rad" \
        else _NO_WRAP
    return channel.name, UNIT_SUFFIX[channel.unit][1], wrap


def _edge_cells(get, cells) -> List[str]:
    """``_fmt(channel.to_edge(get(name)))`` of every cell, the same float operations
    in one loop (a row has ~100 cells, most of them empty)."""
    out = []
    append, isfinite = out.append, math.isfinite
    for name, factor, wrap in cells:
        value = get(name)
        if value is None or not isfinite(value):
            append("")
            continue
        v = value * factor
        if wrap == _WRAP_360:
            v %= 360.0
        elif wrap == _WRAP_180:
            v = (v + 180.0) % 360.0 - 180.0
        append(f"{v:.6g}" if abs(v) < 1e5 else f"{v:.3f}")
    return out


class ReferenceTrack:
    """The recorded attitude samples, for interpolation at row times."""

    def __init__(self) -> None:
        self._samples: Deque[AttitudeSample] = deque()
        self.latest_time = -math.inf

    def add(self, sample: AttitudeSample) -> None:
        if sample.time_s <= self.latest_time:
            return
        self._samples.append(sample)
        self.latest_time = sample.time_s

    def at(self, t: float) -> Optional[Tuple[float, float, float]]:
        samples = self._samples
        while len(samples) >= 2 and samples[1].time_s <= t:
            samples.popleft()
        if not samples:
            return None
        a = samples[0]
        if a.time_s == t:
            return a.roll_rad, a.pitch_rad, a.yaw_rad
        if len(samples) < 2 or a.time_s > t:
            return None
        b = samples[1]
        gap = b.time_s - a.time_s
        if gap > REF_MAX_GAP_S:
            return None
        w = (t - a.time_s) / gap
        roll = a.roll_rad + w * wrap_pi(b.roll_rad - a.roll_rad)
        pitch = a.pitch_rad + w * (b.pitch_rad - a.pitch_rad)
        yaw = a.yaw_rad + w * wrap_pi(b.yaw_rad - a.yaw_rad)
        return wrap_pi(roll), pitch, yaw % TWO_PI


class GpsReferenceTrack:
    """The recorded GPS course and ground speed, for interpolation at row times."""

    def __init__(self) -> None:
        self._samples: Deque[Tuple[float, float, float]] = deque()  # (t, course, speed)
        self.latest_time = -math.inf
        self.seen = False

    def add(self, sample: GpsSample) -> None:
        if (sample.instance != 0 or not sample.has_fix or sample.course_rad is None
                or sample.ground_speed_m_s is None or sample.time_s <= self.latest_time):
            return
        self.seen = True
        self._samples.append((sample.time_s, sample.course_rad, sample.ground_speed_m_s))
        self.latest_time = sample.time_s

    def at(self, t: float) -> Optional[Tuple[float, float]]:
        samples = self._samples
        while len(samples) >= 2 and samples[1][0] <= t:
            samples.popleft()
        if not samples or samples[0][0] > t:
            return None
        t0, c0, v0 = samples[0]
        if t0 == t:
            return c0, v0
        if len(samples) < 2 or samples[1][0] - t0 > REF_MAX_GAP_S:
            return None
        t1, c1, v1 = samples[1]
        w = (t - t0) / (t1 - t0)
        return (c0 + w * wrap_pi(c1 - c0)) % TWO_PI, v0 + w * (v1 - v0)


def gps_reference_kind(channel) -> Optional[str]:
    """"track" / "groundspeed" when a channel estimates what the GPS measures."""
    if channel.unit == "rad_2pi" and channel.name.startswith("track"):
        return "track"
    if channel.unit == "m_s" and channel.name.startswith("groundspeed"):
        return "groundspeed"
    return None


class Score:
    """Running error statistics of one estimate column against the reference."""

    __slots__ = ("n_rows", "n_value", "n_scored", "sum_sq", "max_abs", "angle")

    def __init__(self, angle: bool = True) -> None:
        self.angle = angle  # angles in degrees (wrapped); otherwise SI as is (m/s)
        self.n_rows = self.n_value = self.n_scored = 0
        self.sum_sq = 0.0
        self.max_abs = 0.0

    def add(self, value: Optional[float], ref: Optional[float]) -> None:
        self.n_rows += 1
        if value is None:
            return
        self.n_value += 1
        if ref is None:
            return
        err = abs(math.degrees(wrap_pi(value - ref))) if self.angle else abs(value - ref)
        self.n_scored += 1
        self.sum_sq += err * err
        self.max_abs = max(self.max_abs, err)

    def to_json(self) -> dict:
        rms = math.sqrt(self.sum_sq / self.n_scored) if self.n_scored else None
        unit = "deg" if self.angle else "m_s"
        return {f"rms_{unit}": None if rms is None else round(rms, 4),
                f"max_{unit}": round(self.max_abs, 4) if self.n_scored else None,
                "availability": round(self.n_value / self.n_rows, 4) if self.n_rows else 0.0,
                "scored_rows": self.n_scored}


class ReplayWriter:
    """Writes rows as reference samples make them complete; scores as it goes."""

    def __init__(self, out_dir: Path, registry: ChannelRegistry, label_names: Sequence[str]):
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.registry = registry
        self.channels = list(registry)
        self.label_names = list(label_names)
        # Column order: times, the virtual outputs, their source labels, every other
        # channel in component order, the recorded reference, per-sensor health.
        self.virtual_channels = [c for v in VIRTUAL for c in self.channels if c.name == v]
        self.other_channels = [c for c in self.channels if c.name not in VIRTUAL]
        self.channels = self.virtual_channels + self.other_channels
        ordered = self.channels
        self.columns = (["time_boot_s", "log_time_s"] + [c.column for c in self.virtual_channels]
                        + self.label_names + [c.column for c in self.other_channels]
                        + [f"ref_{a}_deg" for a in REF_AXES] + ["ref_track_deg", "ref_groundspeed_m_s"]
                        + [f"health_{s}" for s in SENSORS])
        self._csv_file = open(self.out_dir / "estimates.csv", "w", newline="", encoding="utf-8")
        self._csv = csv.writer(self._csv_file, lineterminator="\n")
        self._csv.writerow(self.columns)
        self._events_file = open(self.out_dir / "events.jsonl", "w", encoding="utf-8")
        self.reference = ReferenceTrack()
        self.gps_reference = GpsReferenceTrack()
        self._pending: Deque[Snapshot] = deque()
        self.scores: Dict[str, Score] = {c.column: Score() for c in ordered if c.reference}
        self.gps_scored = [(c, gps_reference_kind(c)) for c in ordered if gps_reference_kind(c)]
        for c, kind in self.gps_scored:
            self.scores[c.column] = Score(angle=kind == "track")
        # what each row reads, resolved once (a row has ~100 cells)
        self._virtual_cells = [_edge_cell(c) for c in self.virtual_channels]
        self._other_cells = [_edge_cell(c) for c in self.other_channels]
        self._ref_scores = [(c.name, self.scores[c.column], REF_AXES.index(c.reference))
                            for c in self.channels if c.reference]
        self._gps_scores = [(c.name, self.scores[c.column], 0 if kind == "track" else 1)
                            for c, kind in self.gps_scored]
        self.rows = 0
        self.events = 0
        self.first_time: Optional[float] = None
        self.last_time: Optional[float] = None

    # -- input ---------------------------------------------------------------
    def add_reference(self, sample) -> None:
        """A recorded (never injected) attitude or GPS sample."""
        if isinstance(sample, GpsSample):
            self.gps_reference.add(sample)
        else:
            self.reference.add(sample)
        self._drain(force=False)

    def add_snapshot(self, snap: Snapshot) -> None:
        for event in snap.events:
            self.write_event(event)
        self._pending.append(snap)
        self._drain(force=False)

    def write_event(self, event: HealthEvent) -> None:
        self._events_file.write(json.dumps(event.to_json(), sort_keys=True) + "\n")
        self._events_file.flush()
        self.events += 1

    # -- output --------------------------------------------------------------
    def _drain(self, force: bool) -> None:
        pending = self._pending
        while pending:
            snap = pending[0]
            t = snap.time_s
            ready = (force or (pending[-1].time_s - t) > REF_WAIT_S
                     or (self.reference.latest_time >= t
                         and (not self.gps_reference.seen or self.gps_reference.latest_time >= t)))
            if not ready:
                return
            pending.popleft()
            self._write_row(snap, self.reference.at(t), self.gps_reference.at(t))

    def _write_row(self, snap: Snapshot, ref, gps_ref=None) -> None:
        values, get = snap.values, snap.values.get
        labels = snap.labels
        row: List[str] = [f"{snap.time_s:.6f}", f"{snap.log_time_s:.6f}"]
        row += _edge_cells(get, self._virtual_cells)
        row += [labels.get(name, "") for name in self.label_names]
        row += _edge_cells(get, self._other_cells)
        if ref is None:
            row += ("", "", "")
        else:
            row += (_fmt(math.degrees(ref[0])), _fmt(math.degrees(ref[1])),
                    _fmt(math.degrees(ref[2]) % 360.0))
        row.append("" if gps_ref is None else _fmt(math.degrees(gps_ref[0]) % 360.0))
        row.append("" if gps_ref is None else _fmt(gps_ref[1]))
        health = snap.health
        row += [health[s].state.value if s in health else "" for s in SENSORS]
        self._csv.writerow(row)
        self.rows += 1
        if self.first_time is None:
            self.first_time = snap.time_s
        self.last_time = snap.time_s
        for name, score, axis in self._ref_scores:
            score.add(get(name), None if ref is None else ref[axis])
        for name, score, index in self._gps_scores:
            score.add(get(name), None if gps_ref is None else gps_ref[index])
        if self.rows % 200 == 0:
            self._csv_file.flush()

    def close(self) -> None:
        self._drain(force=True)
        self._csv_file.flush()
        self._csv_file.close()
        self._events_file.close()

    def estimator_scores(self) -> dict:
        return {column: score.to_json() for column, score in self.scores.items()}


def write_json_atomic(path: Path, data: dict) -> None:
    """Write JSON so a reader never sees half a file (write + rename)."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    buf = io.StringIO()
    json.dump(data, buf, indent=2, sort_keys=True)
    buf.write("\n")
    tmp.write_text(buf.getvalue(), encoding="utf-8")
    tmp.replace(path)
