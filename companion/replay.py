"""Replay a recorded log through the pipeline, as fast as the machine allows.

Python entry point (public): :func:`replay_log`. The CLI wrapper is
``companion replay`` (:mod:`companion.replay_cli`). Writes ``estimates.csv``,
``events.jsonl`` and ``summary.json`` into the output folder.

This module is the replay *driver*: it reads the file (through
``mavlink_bridge``), measures wall time for the summary and shows progress; the
estimation itself is the same :class:`~companion.chain.SampleChain` the live
service runs.
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path
from typing import Optional, Sequence, Union

from .config import config_to_dict, load_config
from .fleet.flight_stats import FlightHealthStats
from .inject import Injection, parse_injections
from .outputs import ReplayWriter, write_json_atomic
from .chain import SampleChain
from .truth_scoring import score_against_truth, truth_path_for

log = logging.getLogger(__name__)


def _progress_bar(total_bytes: int, enabled: bool, desc: str):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total_bytes, unit="B", unit_scale=True, desc=desc, leave=False)


def replay_log(path: Union[str, Path], out_dir: Union[str, Path],
               injections: Sequence[Union[str, Injection]] = (), config=None,
               config_path: Optional[Union[str, Path]] = None, progress: bool = False) -> dict:
    """Replay ``path`` into ``out_dir``; returns the summary (also ``summary.json``).

    Interrupted (KeyboardInterrupt): the rows and events so far are kept, the summary
    of them is written with ``"interrupted": true``, and the interrupt is re-raised.

    ``injections`` are :class:`~companion.inject.Injection` objects or spec strings.
    """
    path = Path(path)
    out_dir = Path(out_dir)
    if config is None:
        config = load_config(config_path)
    injections = [i if isinstance(i, Injection) else parse_injections([i])[0] for i in injections]
    wall_start = time.perf_counter()
    source, batches, decode_stats = open_input(path)
    writer_box = {}
    chain = SampleChain(config, injections,
                        on_reference=lambda s: writer_box["w"].add_reference(s))
    chain.look_ahead(config.prefilter.replay_lookahead_s)  # pre-filter in windows
    writer = ReplayWriter(out_dir, chain.core.registry, chain.core.label_names)
    writer_box["w"] = writer
    trend = FlightHealthStats(chain.core)  # summary["health_trend"], read by fleet.json
    bar = _progress_bar(source.size_bytes, progress, path.name)
    switches = 0
    samples = (s for batch in batches for s in batch) if bar is None else \
        _with_progress(batches, source, bar)
    add_snapshot, add_trend = writer.add_snapshot, trend.add
    interrupted = False
    try:
        for snap in chain.feed(samples):
            add_snapshot(snap)
            add_trend(snap)
            if snap.diagnostics.get("frontend_switches"):
                switches += _log_switches(snap, chain.injector.log_start_s())
        for snap in chain.flush():
            add_snapshot(snap)
            add_trend(snap)
            switches += _log_switches(snap, chain.injector.log_start_s())
    except KeyboardInterrupt:  # Ctrl-C: keep what was computed, summary marked, re-raised
        interrupted = True
    finally:
        writer.close()
        source.close()
        if bar is not None:
            bar.update(max(source.size_bytes - bar.n, 0))
            bar.close()
    wall = time.perf_counter() - wall_start
    duration = 0.0
    if writer.first_time is not None and writer.last_time is not None:
        duration = writer.last_time - writer.first_time
    decode = decode_stats()
    summary = {
        "schema": 1,
        "input": str(path),
        "input_kind": source.kind,
        "messages_read": source.messages_read,
        "bad_frames": decode["bad_frames"],
        "read_errors": source.read_errors,
        "decode": decode,
        "pipeline": chain.counters(),
        "component_errors": dict(sorted(chain.core.errors.items())),
        "flight_duration_s": round(duration, 3),
        "wall_time_s": round(wall, 3),
        "realtime_factor": round(duration / wall, 2) if wall > 0 else None,
        "rows": writer.rows,
        "events": writer.events,
        "source_switches": switches,
        "injections": [i.to_json() for i in injections],
        "log_start_time_boot_s": chain.injector.log_start_s(),
        "estimators": writer.estimator_scores(),
        "config": config_to_dict(config),
        "vehicle": trend.vehicle(),
        "health_trend": trend.to_json(getattr(config, "health", None)),
    }
    truth = truth_path_for(path)
    if truth is not None:
        windows = [(f"during {i.spec}", i.start_s, i.end_s) for i in injections]
        summary["truth"] = str(truth)
        summary["estimators_vs_truth"] = score_against_truth(
            out_dir / "estimates.csv", truth, list(chain.core.registry), windows)
    if interrupted:
        summary["interrupted"] = True
    write_json_atomic(out_dir / "summary.json", _jsonable(summary))
    if interrupted:
        raise KeyboardInterrupt(f"replay interrupted; partial summary in {out_dir / 'summary.json'}")
    return summary


def open_input(path: Path):
    """(source, iterator of sample lists, stats function) for a ``.tlog``/``.bin``/``.ulg`` log.

    What every reader of a log file uses (the replay, the report's spectrogram), so
    that all formats decode the same way."""
    if path.suffix.lower() == ".ulg":
        from mavlink_bridge.ulog_source import UlogSource

        source = UlogSource(path)
        stats = lambda: {"messages": source.messages_read, "bad_frames": 0,  # noqa: E731
                         "decoded": {"ulog_samples": source.messages_read},
                         "rejected": dict(source.rejected), "ignored_types": 0}
        return source, ((s,) for s in source.samples()), stats
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log

    decoder = Decoder()
    source = open_log(path, only=decoder.message_types)  # the others are only counted
    return source, (decoder.decode(m, t) for m, t in source), decoder.stats.to_dict


def _with_progress(batches, source, bar):
    """The samples of ``batches``, moving the progress bar every 500 batches."""
    last_pos = 0
    for n, batch in enumerate(batches):
        yield from batch
        if n % 500 == 0:
            pos = getattr(source, "bytes_read", 0)
            bar.update(max(pos - last_pos, 0))
            last_pos = pos


def _log_switches(snap, log_start_s: Optional[float]) -> int:
    """Log each source switch at its autopilot time and at its time from the log's
    start (the time base of ``--inject``: "ahrs:loss@300" shows as "log +300.0 s")."""
    messages = snap.diagnostics.get("frontend_switches") or ()
    rel = "" if log_start_s is None else f" (log +{snap.time_s - log_start_s:.1f} s)"
    for message in messages:
        log.info("t=%.2f s%s %s", snap.time_s, rel, message)
    return len(messages)


def _jsonable(value):
    """NaN/inf are not JSON: make them null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value
