"""Many logs at once: ``run_batch`` replays every log in its own process (one per
core by default), one output folder per log, and writes an index report
``OUT/index.html`` (+ ``OUT/index.json``) with one row per log.

A log that fails — an exception in the replay, a worker that dies, a file with no
readable data — becomes a row with its status and error; the batch carries on.
Rows are in input order and every number comes from the log's own summary.json,
so the same inputs give the same index.
"""

from __future__ import annotations

import concurrent.futures as cf
import glob
import json
import logging
import multiprocessing
import os
import traceback
from pathlib import Path
from typing import Dict, Iterable, List, Optional, Sequence

log = logging.getLogger(__name__)

def _is_log(path: Path) -> bool:
    from mavlink_bridge.logs import is_log_file  # the replay's own notion of a log file

    return is_log_file(path)
INDEX_NAME = "index.html"
#: health states that count as a detection in the index
DETECTION_STATES = ("suspect", "failed")
#: more bad frames than this fraction of the messages read marks a log "degraded"
#: (the real ArduPlane log has 13 in 26,183: 0.05 %, which is normal for a radio link)
BAD_FRAME_FRACTION = 0.01


def expand_inputs(inputs: Iterable) -> List[Path]:
    """Files, folders (their logs, sorted) and glob patterns -> a list of log files."""
    out: List[Path] = []
    for item in inputs:
        path = Path(item)
        if path.is_dir():
            out.extend(sorted(p for p in path.iterdir() if _is_log(p)))
        elif any(ch in str(item) for ch in "*?[") and not path.exists():
            out.extend(sorted(Path(p) for p in glob.glob(str(item))))
        else:
            out.append(path)
    seen, unique = set(), []
    for path in out:
        key = str(path.resolve()) if path.exists() else str(path)
        if key not in seen:
            seen.add(key)
            unique.append(path)
    return unique


def output_dirs(logs: Sequence[Path], out_root: Path) -> List[Path]:
    """One folder per log named after its stem; repeated stems get ``_2``, ``_3`` …"""
    used: Dict[str, int] = {}
    dirs = []
    for path in logs:
        stem = path.stem or "log"
        used[stem] = used.get(stem, 0) + 1
        dirs.append(out_root / (stem if used[stem] == 1 else f"{stem}_{used[stem]}"))
    return dirs


def _replay_one(log_path: str, out_dir: str, injections: Sequence[str],
                config_path: Optional[str], report: bool) -> dict:
    """Worker: replay one log (and render its report). Never raises."""
    result = {"log": log_path, "out_dir": out_dir, "status": "ok", "error": ""}
    try:
        from .config import load_config
        from .replay import replay_log

        Path(out_dir).mkdir(parents=True, exist_ok=True)
        config = load_config(config_path)  # None -> defaults
        replay_log(Path(log_path), Path(out_dir), injections=tuple(injections), config=config,
                   progress=False)
    except Exception as exc:  # noqa: BLE001 - a bad log must not end the batch
        result.update(status="failed", error=f"{type(exc).__name__}: {exc}",
                      traceback=traceback.format_exc(limit=8))
        return result
    if report:
        try:
            from .report import render_report

            render_report(Path(out_dir))
        except Exception as exc:  # noqa: BLE001
            result.update(status="report failed", error=f"{type(exc).__name__}: {exc}",
                          traceback=traceback.format_exc(limit=8))
    return result


def _number(summary: dict, *keys):
    for key in keys:
        value = summary.get(key)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return value
    return None


def _read_summary(out_dir: Path, row: dict) -> Optional[dict]:
    """The log's summary.json, {} if unreadable (noted in the row), None if absent."""
    path = out_dir / "summary.json"
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        row["error"] = row["error"] or f"summary.json unreadable: {exc}"
        return {}


def _fault_onset(summary: dict) -> Optional[float]:
    """Autopilot time of the first injected fault (None without injections)."""
    injections = summary.get("injections")
    starts = [i.get("start_s") for i in injections or [] if isinstance(i, dict)
              and isinstance(i.get("start_s"), (int, float))]
    log_start = _number(summary, "log_start_time_boot_s")
    return log_start + min(starts) if starts and log_start is not None else None


def _summary_fields(summary: dict, row: dict) -> None:
    """Duration, counts and RMS columns of the row, from the summary."""
    row["duration_s"] = _number(summary, "flight_duration_s", "duration_s")
    row["messages"] = _number(summary, "messages_read", "messages")
    row["bad_frames"] = _number(summary, "bad_frames")
    injections = summary.get("injections")
    row["faults"] = len(injections) if isinstance(injections, list) else 0
    estimators = summary.get("estimators") if isinstance(summary.get("estimators"), dict) else {}
    row["rms_deg"] = {c: e.get("rms_deg") for c, e in estimators.items()
                      if isinstance(e, dict) and isinstance(e.get("rms_deg"), (int, float))}


def _judge_status(summary: dict, row: dict) -> None:
    """An ``ok`` replay becomes ``no data`` (nothing out) or ``degraded`` (too many
    bad frames, component errors)."""
    if row["status"] != "ok":
        return
    rows_written = _number(summary, "rows")
    component_errors = summary.get("component_errors") or {}
    if not row["messages"] or rows_written == 0:
        row.update(status="no data", error=row["error"] or
                   f"no output epochs ({row['messages'] or 0} messages read, "
                   f"{row['bad_frames'] or 0} bad frames)")
    elif (row["bad_frames"] or 0) > BAD_FRAME_FRACTION * row["messages"] or component_errors:
        row["status"] = "degraded"
        problems = [f"{row['bad_frames']} bad frames"] if row["bad_frames"] else []
        if isinstance(component_errors, dict) and component_errors:
            problems.append("component errors: " + ", ".join(
                f"{k} {v}" for k, v in sorted(component_errors.items())))
        row["error"] = row["error"] or "; ".join(problems)


def _detection_times(events_path: Path) -> List:
    """time_boot_s of every suspect/failed transition in events.jsonl."""
    times = []
    for line in events_path.read_text(errors="replace").splitlines():
        try:
            event = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(event, dict) and event.get("state") in DETECTION_STATES:
            times.append(event.get("time_boot_s"))
    return times


def _detection_fields(times: List, onset: Optional[float], row: dict) -> None:
    row["detections"] = len(times)
    finite = [t for t in times if isinstance(t, (int, float))]
    row["first_detection_s"] = min(finite) if finite else None
    after = [t for t in finite if onset is not None and t >= onset]
    # how long after the first injected fault the monitor first said suspect/failed
    row["detection_delay_s"] = round(min(after) - onset, 6) if after else None


def index_row(result: dict) -> dict:
    """Index row for one log from the worker's result and the files it left."""
    out_dir = Path(result["out_dir"])
    row = {"log": result["log"], "out_dir": out_dir.name, "status": result["status"],
           "error": result.get("error", ""), "duration_s": None, "messages": None,
           "bad_frames": None, "faults": 0, "detections": 0, "first_detection_s": None,
           "detection_delay_s": None,
           "rms_deg": {}, "report": None}
    onset = None
    summary = _read_summary(out_dir, row)
    if summary is not None:
        _summary_fields(summary, row)
        onset = _fault_onset(summary)
        _judge_status(summary, row)
    elif row["status"] == "ok":
        row.update(status="failed", error="replay wrote no summary.json")
    events_path = out_dir / "events.jsonl"
    if events_path.exists():
        _detection_fields(_detection_times(events_path), onset, row)
    if (out_dir / "report.html").exists():
        row["report"] = f"{out_dir.name}/report.html"
    return row


def write_index(rows: List[dict], out_root: Path) -> Path:
    from .report import html

    columns = sorted({c for r in rows for c in r["rms_deg"]})
    headers = ["log", "status", "problem", "duration [s]", "messages", "bad frames", "faults injected",
               "detections", "first detection (time_boot_s)", "detection delay after first fault [s]"] \
        + [f"RMS {c}" for c in columns]
    body = []
    for r in rows:
        name = Path(r["log"]).name
        link = (f'<td><a href="{html.esc(r["report"])}">{html.esc(name)}</a></td>' if r["report"]
                else html.text_cell(name))
        cells = [link, html.text_cell(r["status"]), f'<td class="err">{html.esc(r["error"])}</td>',
                 html.num_cell(r["duration_s"], 1), html.num_cell(r["messages"], 0),
                 html.num_cell(r["bad_frames"], 0), html.num_cell(r["faults"], 0),
                 html.num_cell(r["detections"], 0), html.num_cell(r["first_detection_s"], 2),
                 html.num_cell(r.get("detection_delay_s"), 2)]
        cells += [html.num_cell(r["rms_deg"].get(c), 2) for c in columns]
        cls = {"ok": ""}.get(r["status"], "failed" if r["status"] in ("failed", "no data") else "degraded")
        body.append(html.row(cells, cls))
    failed = sum(r["status"] not in ("ok", "degraded") for r in rows)
    page = (f"<h1>Replay batch: {len(rows)} logs</h1><p class=\"note\">{len(rows) - failed} replayed, "
            f"{failed} failed or empty. Click a header to sort; a log's name opens its report.</p>"
            + '<div class="wide">' + html.table(headers, body, table_id="index") + "</div>"
            + '<p class="note">RMS columns: error in degrees against the recorded attitude, from each '
            "log's summary.json.</p>")
    path = out_root / INDEX_NAME
    path.write_text(html.page(f"Replay batch ({len(rows)} logs)", page), encoding="utf-8")
    (out_root / "index.json").write_text(json.dumps(rows, indent=2, sort_keys=True) + "\n")
    return path


def _run_pool(worker, args: List[tuple], jobs: int, results: List[Optional[dict]],
              indices: Sequence[int]) -> List[int]:
    """Run ``indices`` of ``args`` in one pool; returns the indices lost to a broken
    pool (a worker killed by the OS or by a crash in native code)."""
    lost: List[int] = []
    # spawn: workers start clean (no inherited threads or sockets from the caller)
    with cf.ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(worker, *args[i]): i for i in indices}
        for future in cf.as_completed(futures):
            i = futures[future]
            try:
                results[i] = future.result()
            except cf.process.BrokenProcessPool:
                lost.append(i)
                continue
            except Exception as exc:  # noqa: BLE001 - e.g. an unpicklable result
                results[i] = {"log": args[i][0], "out_dir": args[i][1], "status": "failed",
                              "error": f"{type(exc).__name__}: {exc}"}
            log.debug("batch: %s worker finished (%s)", Path(args[i][0]).name, results[i]["status"])
    return sorted(lost)


def _skip_up_to_date(args: List[tuple], results: List[Optional[dict]], wanted: List[Optional[dict]]) -> List[int]:
    """Fill ``results`` for logs whose outputs are complete and current; the rest to run."""
    from .fleet import manifest

    todo = []
    for i, a in enumerate(args):
        have = manifest.is_up_to_date(Path(a[1]), wanted[i])
        if have is None:
            todo.append(i)
        else:
            results[i] = {"log": a[0], "out_dir": a[1], "status": have["status"], "error": have["error"]}
    if len(todo) < len(args):
        log.info("batch: %d of %d logs up to date (same input, settings and version), skipped",
                 len(args) - len(todo), len(args))
    return todo


def _write_fleet(rows: List[dict], out_root: Path) -> None:
    """fleet.json/fleet.html; a failure here is logged, never loses the index."""
    try:
        from .fleet.trends import write_fleet

        write_fleet(rows, out_root)
    except Exception:  # noqa: BLE001 - the trends are a view over outputs already written
        log.exception("batch: could not write the fleet health trends")


def run_batch(inputs: List[Path], out_root: Path, injections: Sequence[str] = (),
              config_path: Optional[Path] = None, report: bool = True,
              jobs: Optional[int] = None, _worker=None, scheduler: Optional[str] = None) -> Path:
    """Replay every log in ``inputs`` (files, folders or globs) in parallel into
    ``out_root/<log stem>/`` and write ``out_root/index.html``; returns its path.

    ``injections`` are ``--inject`` spec strings applied to every log. When a worker
    process dies, the logs it took down with the pool are re-run one per fresh
    process, so only the log that kills its process is marked failed. ``scheduler``
    (``tcp://host:port``) runs each log as a task on that Dask cluster instead
    (:mod:`companion.fleet.dask_batch`). Logs whose outputs are complete and current
    (:mod:`companion.fleet.manifest`) are not replayed again. Also writes
    ``out_root/fleet.json`` and ``fleet.html`` (:mod:`companion.fleet.trends`).
    """
    from .fleet import manifest

    worker = _worker or _replay_one
    out_root = Path(out_root)
    out_root.mkdir(parents=True, exist_ok=True)
    logs = expand_inputs(inputs)
    dirs = output_dirs(logs, out_root)
    jobs = max(1, min(jobs or os.cpu_count() or 1, max(1, len(logs))))
    results: List[Optional[dict]] = [None] * len(logs)
    args = [(str(p), str(d), tuple(str(i) for i in injections),
             str(config_path) if config_path else None, report) for p, d in zip(logs, dirs)]
    settings = None
    if args and _worker is None:
        try:
            settings = manifest.settings_hash(args[0][3], args[0][2], report)
        except Exception as exc:  # noqa: BLE001 - a bad config fails every log below, as before
            log.warning("batch: settings not hashable (%s); nothing is skipped", exc)
    wanted = [manifest.expected(Path(a[0]), settings) if settings else None for a in args]
    todo = _skip_up_to_date(args, results, wanted)
    if scheduler is not None:
        from .fleet.dask_batch import run_on_dask

        run_on_dask(scheduler, args, results, todo)
    else:
        log.info("batch: %d logs, %d worker processes", len(todo), jobs)
        lost = _run_pool(worker, args, jobs, results, todo) if todo else []
        for i in lost:  # isolate: one process per log that was in a broken pool
            if _run_pool(worker, args, 1, results, [i]):
                results[i] = {"log": args[i][0], "out_dir": args[i][1], "status": "failed",
                              "error": "worker process died (killed or crashed) while replaying this log"}
    for i in todo:
        if results[i] is not None:
            want = wanted[i] and dict(wanted[i], **(results[i].get("worker_version") or {}))
            manifest.write(Path(args[i][1]), want, results[i])
    rows = [index_row(r) for r in results if r is not None]
    for row in rows:
        log.info("batch: %s: %s%s", Path(row["log"]).name, row["status"],
                 f" ({row['error']})" if row["error"] else "")
    index = write_index(rows, out_root)
    _write_fleet(rows, out_root)
    return index
