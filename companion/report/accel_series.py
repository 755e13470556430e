"""Raw and pre-filtered specific force for the report's spectrogram.

Preferred source: ``accel_raw_<x|y|z>_m_s2`` / ``accel_filt_<x|y|z>_m_s2`` columns in
estimates.csv (only at the output-epoch rate). The replay does not write them today,
so the fallback re-reads the log named in ``summary.json`` (through the replay's own
:func:`~companion.replay.open_input`, so every log format works) and runs the same chain
the replay ran up to the pre-filter — same time base, same injections (from the
summary's specs), the pre-filter built from the summary's recorded config — and
records every primary-IMU sample before and after the filter at the full IMU rate.
Any failure (log moved, config from another version, no IMU) returns None with the
reason; the report then says why there is no spectrogram.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional, Tuple

import numpy as np

from .data import ReplayOutputs

log = logging.getLogger(__name__)


@dataclass
class AccelSeries:
    """Raw and pre-filtered specific force over time, for the report's spectrogram."""

    time_s: np.ndarray  # autopilot time
    raw: np.ndarray  # (N, 3) m/s², body FRD
    filtered: np.ndarray  # (N, 3)
    axes: Tuple[str, ...]  # which of x, y, z are present
    origin: str  # human description of where the data came from


def from_columns(outputs: ReplayOutputs) -> Optional[AccelSeries]:
    axes = tuple(a for a in "xyz" if f"accel_raw_{a}_m_s2" in outputs.numeric
                 and f"accel_filt_{a}_m_s2" in outputs.numeric)
    if not axes:
        return None
    raw = np.column_stack([outputs.numeric[f"accel_raw_{a}_m_s2"] for a in axes])
    filt = np.column_stack([outputs.numeric[f"accel_filt_{a}_m_s2"] for a in axes])
    return AccelSeries(outputs.time_s, raw, filt, axes, "estimates.csv columns (output-epoch rate)")


def from_log(outputs: ReplayOutputs) -> Tuple[Optional[AccelSeries], str]:
    """Re-run time base + injections + pre-filter over the log; (series, why-not)."""
    summary = outputs.summary
    path = Path(str(summary.get("input", "")))
    if not summary.get("input") or not path.is_file():
        return None, f"the log {str(path)!r} named in summary.json is not readable here"
    try:
        from ..config import config_from_mapping, load_config
        from ..core import Component, Core
        from ..inject import parse_injections
        from ..prefilter.component import PrefilterComponent
        from ..replay import open_input
        from ..chain import SampleChain
        from ..samples import ImuSample

        try:
            config = config_from_mapping(summary.get("config") or {})
        except Exception as exc:  # noqa: BLE001 - config from another version
            log.info("report: recorded config not loadable (%s); using defaults", exc)
            config = load_config()
        specs = [i.get("spec") if isinstance(i, dict) else i for i in summary.get("injections") or []]
        injections = parse_injections([s for s in specs if isinstance(s, str)])
        rows: List[tuple] = []

        class Tap(Component):
            """Runs after the pre-filter's observe: records the pair for each IMU sample."""

            name = "report_accel_tap"

            def observe(self, sample, cache):
                if not isinstance(sample, ImuSample):
                    return
                if cache.primary_imu_instance not in (None, sample.instance):
                    return
                f = cache.filtered_imu
                if f is not None and f.time_s == sample.time_s:
                    rows.append((sample.time_s, *sample.specific_force_m_s2, *f.specific_force_m_s2))

        core = Core([PrefilterComponent(config.prefilter), Tap()])
        chain = SampleChain(config, injections, core=core)
        source, batches, _ = open_input(path)
        try:
            for samples in batches:
                for sample in samples:
                    chain.push(sample)
            chain.flush()
        finally:
            source.close()
    except Exception as exc:  # noqa: BLE001 - a report must not die on this view
        log.warning("report: cannot recompute the pre-filter from %s: %s", path, exc)
        return None, f"re-running the pre-filter over the log failed ({type(exc).__name__}: {exc})"
    if len(rows) < 64:
        return None, f"the log has only {len(rows)} primary IMU samples"
    data = np.array(rows, dtype=float)
    origin = (f"recomputed from {path.name}: every primary IMU sample through the replay's time base, "
              "injections and pre-filter (config as recorded in summary.json)")
    return AccelSeries(data[:, 0], data[:, 1:4], data[:, 4:7], ("x", "y", "z"), origin), ""


def accel_series(outputs: ReplayOutputs) -> Tuple[Optional[AccelSeries], str]:
    series = from_columns(outputs)
    if series is not None:
        return series, ""
    return from_log(outputs)
