"""``render_report(out_dir)``: DIR/report.html plus every figure as DIR/<name>.png.

The accuracy table takes its numbers from ``summary.json`` verbatim (the replay's
scoring is the one source of truth); an estimator the summary does not score is
listed as "not scored" rather than re-scored here, so the two can never disagree.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import List, Optional


from ..health_types import SENSORS
from . import figures, html
from .data import AXES, VIRTUAL_COLUMN, Estimator, ReplayOutputs, axis_of, load_outputs
from .accel_series import accel_series
from .injections import parse_injections
from .paper import CITATION, OTHER_SECTIONS, TABLE_1

log = logging.getLogger(__name__)

REPORT_NAME = "report.html"
_VARIABLE = {"roll": "Roll angle", "pitch": "Pitch angle", "heading": "Heading",
             "track": "Track angle", "groundspeed": "Ground speed"}


def _metric(entry: Optional[dict], *keys):
    if not isinstance(entry, dict):
        return None
    for key in keys:
        value = entry.get(key)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return value
    return None


def accuracy_rows(outputs: ReplayOutputs) -> List[dict]:
    """Rows of the Table-1-style accuracy table.

    Paper rows first in the paper's order (with our column, or marked missing), then
    every other column the summary scores or the CSV carries (EKF, virtual outputs …).
    """
    scored = outputs.summary.get("estimators")
    scored = scored if isinstance(scored, dict) else {}
    present = {e.column: e for e in outputs.estimators}
    rows = []
    for paper in TABLE_1:
        entry = scored.get(paper.column)
        rows.append(dict(number=str(paper.number), variable=paper.variable,
                         section=f"Kosacki & Tomczyk \u00a7{paper.section}", column=paper.column,
                         paper_rms=paper.rms_deg, entry=entry,
                         status=("scored" if isinstance(entry, dict) else
                                 "not scored" if paper.column in present else "not in this replay")))
    listed = {r["column"] for r in rows}
    extra = [c for c in scored if c not in listed] + [c for c in present if c not in listed and c not in scored]
    rank = {c: i for i, c in enumerate(OTHER_SECTIONS)}
    extra.sort(key=lambda c: (rank.get(c, len(rank)), c))
    for column in extra:
        entry = scored.get(column)
        variable, section = OTHER_SECTIONS.get(column, (None, "companion estimator"))
        if variable is None:
            est = present.get(column)
            axis = est.axis if est else axis_of(column, entry if isinstance(entry, dict) else None)
            variable = _VARIABLE.get(axis or "", "\u2014")
        rows.append(dict(number="", variable=variable, section=section, column=column,
                         paper_rms=None, entry=entry,
                         status="scored" if isinstance(entry, dict) else "not scored"))
    return rows


def _accuracy_table(outputs: ReplayOutputs) -> str:
    body = []
    for r in accuracy_rows(outputs):
        entry = r["entry"]
        unit = "m/s" if r["column"].endswith("_m_s") else "deg"
        rms = _metric(entry, "rms_deg", "rms_m_s", "rms")
        mx = _metric(entry, "max_deg", "max_m_s", "max")
        avail = _metric(entry, "availability")
        cells = [html.text_cell(r["number"]), html.text_cell(r["variable"]),
                 html.text_cell(r["section"]), f"<td><code>{html.esc(r['column'])}</code></td>",
                 num_cell_tagged(rms, "rms"), num_cell_tagged(r["paper_rms"], "paper"),
                 num_cell_tagged(mx, "max"),
                 num_cell_tagged(avail, "availability", scale=100.0, digits=1, suffix=" %"),
                 html.text_cell(unit), html.text_cell(r["status"])]
        body.append(html.row(cells, "" if r["status"] == "scored" else "missing"))
    headers = ["No", "Estimated variable", "Algorithm (section)", "Column", "RMS error (this replay)",
               "RMS error (Kosacki & Tomczyk Table 1) [deg]", "Max |error|", "Availability", "Unit", "Status"]
    return html.table(headers, body, table_id="accuracy")


def num_cell_tagged(value, tag: str, **kw) -> str:
    cell = html.num_cell(value, **kw)
    return cell.replace("<td ", f'<td data-metric="{tag}" ', 1)


#: run facts shown first; every other scalar of summary.json follows under "more"
_RUN_KEYS = ("input", "input_kind", "flight_duration_s", "messages_read", "bad_frames", "read_errors",
             "rows", "events", "source_switches", "wall_time_s", "realtime_factor")


def _value_cell(value) -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return html.text_cell(value)
    return html.num_cell(value, digits=0 if isinstance(value, int) else 3)


def _summary_table(summary: dict) -> str:
    flat = {}
    for key, value in summary.items():
        if key in ("estimators", "injections", "config"):
            continue
        if isinstance(value, dict):  # one level of counters, e.g. decode.bad_frames
            flat.update({f"{key}.{k}": v for k, v in value.items() if not isinstance(v, (dict, list))})
        elif not isinstance(value, list):
            flat[key] = value
    first = [k for k in _RUN_KEYS if k in flat]
    rest = [k for k in flat if k not in first]
    main = html.table(["Field", "Value"], [html.row([html.text_cell(k), _value_cell(flat[k])]) for k in first],
                      sortable=False, table_id="summary")
    if not rest:
        return main
    more = html.table(["Field", "Value"], [html.row([html.text_cell(k), _value_cell(flat[k])]) for k in rest],
                      sortable=False, table_id="summary-more")
    return main + f"<details><summary>more counters from summary.json ({len(rest)})</summary>{more}</details>"


def _events_table(events: List[dict]) -> str:
    rows = [html.row([html.num_cell(e.get("time_boot_s"), digits=3), html.text_cell(e.get("sensor", "")),
                      html.text_cell(e.get("state", "")), html.text_cell(e.get("reason", ""))],
                     "failed" if e.get("state") == "failed" else "")
            for e in events]
    return html.table(["time_boot_s", "sensor", "state", "reason"], rows, table_id="events")


def health_sensors(outputs: ReplayOutputs) -> List[str]:
    seen = [e.get("sensor") for e in outputs.events if isinstance(e.get("sensor"), str)]
    seen += [c[len("health_"):] for c in outputs.labels if c.startswith("health_")]
    ordered = [s for s in SENSORS if s in seen]
    return ordered + sorted({s for s in seen if s not in SENSORS}) or list(SENSORS)


def build_figures(outputs: ReplayOutputs, injections, notes: dict) -> List[figures.Figure_]:
    colors = figures.estimator_colors(outputs.estimators)
    scored = outputs.summary.get("estimators") if isinstance(outputs.summary.get("estimators"), dict) else {}
    out: List[Optional[figures.Figure_]] = []
    for axis in AXES:
        out.append(figures.attitude_figure(outputs, axis, injections, colors))
    for axis in AXES + ("track", "groundspeed"):
        # the virtual output first: how well it stands in for the recorded attitude
        virtual = VIRTUAL_COLUMN.get(axis)
        unit = "m_s" if virtual and virtual.endswith("_m_s") else "deg"
        group = ([Estimator(virtual, axis, unit)] if virtual in outputs.numeric
                 else []) + outputs.estimators_on(axis)
        out.append(figures.errors_figure(outputs, axis, group, colors, injections, scored))
    out.append(figures.bandwidth_figure(outputs, injections))
    series, why_not = accel_series(outputs)
    notes["spectrogram"] = why_not
    out.append(figures.spectrogram_figure(series, outputs))
    out.append(figures.health_figure(outputs, health_sensors(outputs), injections))
    return [f for f in out if f is not None]


def _fmt(summary: dict, *keys, digits=1, unit=""):
    for key in keys:
        value = summary.get(key)
        if isinstance(value, (int, float)) and math.isfinite(value):
            return f"{value:.{digits}f}{unit}"
    return "?"


def render_report(out_dir: Path) -> Path:
    """Write ``out_dir/report.html`` and the figures as PNG files; return the HTML path."""
    out_dir = Path(out_dir)
    outputs = load_outputs(out_dir)
    t0 = float(outputs.time_s[0]) if outputs.rows else 0.0
    injections, bad_injections = parse_injections(outputs.summary, t0)
    if bad_injections:
        outputs.problems.append(f"summary.json: {bad_injections} injections not understood")
    notes: dict = {}
    figs = build_figures(outputs, injections, notes)
    for fig in figs:
        (out_dir / fig.name).write_bytes(fig.png)
    _remove_stale_figures(out_dir, {fig.name for fig in figs})

    title = f"Replay report: {Path(str(outputs.summary.get('input', out_dir.name))).name}"
    parts = [f"<h1>{html.esc(title)}</h1>",
             f'<p class="note">{outputs.rows} output epochs, {len(outputs.estimators)} estimator columns, '
             f"{len(outputs.events)} health events, {len(injections)} injected faults; "
             f"flight duration {_fmt(outputs.summary, 'flight_duration_s', 'duration_s')} s.</p>"]
    if outputs.problems:
        parts.append('<ul class="problems">' + "".join(f"<li>{html.esc(p)}</li>" for p in outputs.problems) + "</ul>")
    parts.append("<h2>Run</h2>" + _summary_table(outputs.summary))
    if injections:
        parts.append("<h2>Injected faults</h2>" + html.table(
            ["fault", "start (time_boot_s)", "end (time_boot_s)"],
            [html.row([html.text_cell(i.label), html.num_cell(i.start_s, 3), html.num_cell(i.end_s, 3)])
             for i in injections], table_id="injections"))
    parts.append("<h2>Accuracy (layout of Kosacki &amp; Tomczyk's Table 1)</h2>" + _accuracy_table(outputs)
                 + f'<p class="note">Our columns: RMS, max error and availability exactly as in '
                 f"<code>summary.json</code> (errors against the recorded autopilot attitude). "
                 f"Paper column: {html.esc(CITATION)} (flight tests of a light aircraft at 10 Hz; "
                 "the paper heads it \u201cmean square error value [deg]\u201d). Click a header to sort.</p>")
    sections = [("Attitude over time", lambda f: f.name.startswith("attitude_")),
                ("Errors per estimator", lambda f: f.name.startswith("errors_")),
                ("Pre-filter", lambda f: f.name.startswith("prefilter_")),
                ("Health", lambda f: f.name.startswith("health_"))]
    for heading, wanted in sections:
        chosen = [f for f in figs if wanted(f)]
        parts.append(f"<h2>{html.esc(heading)}</h2>")
        if not chosen:
            parts.append(f'<p class="note">{_missing_note(heading, outputs, notes)}</p>')
        for fig in chosen:
            columns = f' data-columns="{html.esc(" ".join(fig.columns))}"' if fig.columns else ""
            parts.append(f'<figure id="{html.esc(fig.name)}"{columns}>{html.img(fig.png, fig.title, fig.name)}'
                         f"<figcaption><b>{html.esc(fig.title)}</b> ({html.esc(fig.name)}). "
                         f"{html.esc(fig.caption)}</figcaption></figure>")
        if heading == "Pre-filter" and chosen and not any(f.name == "prefilter_spectrogram.png" for f in chosen):
            parts.append(f'<p class="note">{_missing_note(heading, outputs, notes)}</p>')
    parts.append("<h2>Health events</h2>" + (_events_table(outputs.events) if outputs.events
                                               else '<p class="note">No health transitions recorded.</p>'))
    path = out_dir / REPORT_NAME
    path.write_text(html.page(title, "".join(parts)), encoding="utf-8")
    log.info("report written: %s (%d figures)", path, len(figs))
    return path


#: file names the report writes; an older render's leftovers are removed so the folder
#: holds exactly the figures of report.html
_FIGURE_PATTERNS = ("attitude_*.png", "errors_*.png", "error_*.png", "prefilter_*.png", "health_*.png")


def _remove_stale_figures(out_dir: Path, current: set) -> None:
    for pattern in _FIGURE_PATTERNS:
        for path in out_dir.glob(pattern):
            if path.name not in current:
                path.unlink(missing_ok=True)


def _missing_note(heading: str, outputs: ReplayOutputs, notes: dict) -> str:
    if heading == "Pre-filter":
        why = notes.get("spectrogram") or "not enough samples for a spectrogram"
        return html.esc(f"No accelerometer spectrogram: estimates.csv has no accel_raw_<x|y|z>_m_s2 / "
                        f"accel_filt_<x|y|z>_m_s2 columns and {why}.")
    if heading == "Errors per estimator":
        return "No estimator column has a recorded reference to be compared with."
    return "Nothing to plot: estimates.csv has no rows."


__all__ = ["render_report", "accuracy_rows", "REPORT_NAME"]
