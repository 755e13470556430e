"""The report's figures, drawn with matplotlib's Agg backend into PNG bytes.

Every figure is a pure function of the replay outputs, and PNGs are written with
no "Software" metadata, so the same outputs give byte-identical files.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from scipy import signal  # noqa: E402

from .data import (  # noqa: E402
    CIRCULAR, REFERENCE_COLUMN, SOURCE_COLUMN, VIRTUAL_COLUMN, Estimator, ReplayOutputs,
    error_of)
from .injections import DrawnInjection  # noqa: E402

STATE_COLORS = {"ok": "#2ca02c", "suspect": "#ffbf00", "failed": "#d62728",
                "recovering": "#1f77b4", "stale": "#9467bd", "unknown": "#c7c7c7"}
SOURCE_PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2",
                  "#17becf", "#bcbd22", "#7f7f7f", "#d62728")
DPI = 100


@dataclass(frozen=True)
class Figure_:
    """One rendered figure: file name (PNG in the output folder), title, caption."""

    name: str
    title: str
    caption: str
    png: bytes
    columns: tuple = ()  # estimate columns drawn with their own error row


def png_bytes(fig: Figure) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI, metadata={"Software": None})
    plt.close(fig)
    return buffer.getvalue()


def _new(rows: int = 1, cols: int = 1, height: float = 3.2, width: float = 13.0, **kw):
    fig, axes = plt.subplots(rows, cols, figsize=(width, height * rows), squeeze=False, **kw)
    return fig, axes


def _break_wraps(values: np.ndarray) -> np.ndarray:
    """NaN between samples that jump across 0/360 so a line is not drawn through the plot."""
    out = values.astype(float).copy()
    jumps = np.abs(np.diff(out)) > 180.0
    out[1:][jumps] = np.nan
    return out


def finite_series(t: np.ndarray, values: np.ndarray, min_gap_s: float = 1.0):
    """The finite points of a series, with a NaN break wherever consecutive points are
    further apart than max(``min_gap_s``, 5 table rows). A 2.5 Hz reference in a 10 Hz
    table is mostly empty cells: plotted raw it would be isolated, invisible points;
    joined blindly, a rarely available estimate would draw lines across its outages."""
    ok = np.isfinite(values) & np.isfinite(t)
    tt, vv = t[ok], values[ok].astype(float)
    if len(tt) < 2:
        return tt, vv
    row_dt = np.diff(t[np.isfinite(t)])
    gap = max(min_gap_s, 5.0 * float(np.median(row_dt))) if row_dt.size else min_gap_s
    breaks = np.nonzero(np.diff(tt) > gap)[0] + 1
    return np.insert(tt, breaks, np.nan), np.insert(vv, breaks, np.nan)


def estimator_colors(estimators: Sequence[Estimator]) -> Dict[str, str]:
    cmap = plt.get_cmap("tab20")
    order = list(range(0, 20, 2)) + list(range(1, 20, 2))  # the strong colours first
    names = sorted(e.column for e in estimators)
    return {name: matplotlib.colors.to_hex(cmap(order[i % 20])) for i, name in enumerate(names)}


def _shade_sources(ax, t: np.ndarray, labels: Optional[List[str]]) -> List[Patch]:
    """Background colour per active source; returns legend handles."""
    if labels is None or len(t) == 0:
        return []
    names = sorted({s for s in labels if s})
    handles = []
    if names and any(not s for s in labels):  # the virtual output was empty there
        ax.fill_between(t, 0, 1, where=np.array([not s for s in labels]), step="post",
                        transform=ax.get_xaxis_transform(), color="#7f7f7f", alpha=0.18, linewidth=0)
        handles.append(Patch(color="#7f7f7f", alpha=0.3, label="source: none (no output)"))
    trans = ax.get_xaxis_transform()
    arr = np.array(labels, dtype=object)
    for i, name in enumerate(names):
        color = SOURCE_PALETTE[i % len(SOURCE_PALETTE)]
        ax.fill_between(t, 0, 1, where=(arr == name), step="post", transform=trans,
                        color=color, alpha=0.13, linewidth=0)
        handles.append(Patch(color=color, alpha=0.3, label=f"source: {name}"))
    return handles


def _mark_faults(ax, injections: Sequence[DrawnInjection], events: Sequence[dict],
                 t_end: float, sensors: Optional[set] = None) -> List:
    handles = []
    for inj in injections:
        end = inj.end_s if inj.end_s is not None else t_end
        # a red band edged by a solid line at the onset (hatching is slow to rasterise)
        ax.axvspan(inj.start_s, end, facecolor="#d62728", alpha=0.07, linewidth=0)
        ax.axvline(inj.start_s, color="#d62728", linewidth=1.6)
        if inj.end_s is not None:
            ax.axvline(inj.end_s, color="#d62728", linewidth=1.0, linestyle="--")
    if injections:
        handles.append(Patch(facecolor="#d62728", alpha=0.25, edgecolor="#d62728",
                             label="injected fault"))
    seen = set()
    for event in events:
        if sensors is not None and event.get("sensor") not in sensors:
            continue
        state = str(event.get("state", "unknown"))
        color = STATE_COLORS.get(state, "#555555")
        ax.axvline(event["time_boot_s"], color=color, linestyle=":", linewidth=1.0)
        ax.plot([event["time_boot_s"]], [1.0], marker="v", color=color, markersize=7,
                transform=ax.get_xaxis_transform(), clip_on=False)
        if state not in seen:
            seen.add(state)
            handles.append(plt.Line2D([], [], color=color, linestyle=":", marker="v",
                                      label=f"health: {state}"))
    return handles


def attitude_figure(outputs: ReplayOutputs, axis: str, injections, colors) -> Optional[Figure_]:
    t = outputs.time_s
    ref = outputs.column(REFERENCE_COLUMN[axis])
    virtual = outputs.column(VIRTUAL_COLUMN[axis])
    shown = outputs.estimators_on(axis) + (outputs.estimators_on("track") if axis == "heading" else [])
    if len(t) == 0 or (ref is None and virtual is None and not shown):
        return None
    circular = axis in CIRCULAR
    def series(v):
        tt, vv = finite_series(t, v)
        return tt, (_break_wraps(vv % 360.0) if circular else vv)

    fig, axes = _new(height=4.2)
    ax = axes[0][0]
    handles = _shade_sources(ax, t, outputs.labels.get(SOURCE_COLUMN[axis]))
    for est in shown:
        ax.plot(*series(outputs.numeric[est.column]), color=colors[est.column], linewidth=0.8,
                linestyle="--" if est.axis == "track" else "-", label=est.column)
    if virtual is not None:
        ax.plot(*series(virtual), color="#000080", linewidth=2.0, alpha=0.8,
                label=f"{VIRTUAL_COLUMN[axis]} (virtual output)")
    if ref is not None:
        ax.plot(*series(ref), color="black", linewidth=1.2, label=f"{REFERENCE_COLUMN[axis]} (recorded)")
    handles += _mark_faults(ax, injections, outputs.events, float(t[-1]))
    ax.set_xlim(float(t[0]), float(t[-1]))
    ax.set_xlabel("autopilot time [s]")
    ax.set_ylabel(f"{axis} [deg]")
    if circular:
        ax.set_ylim(0, 360)
        ax.set_yticks(range(0, 361, 90))
    ax.grid(True, alpha=0.3)
    line_handles, _ = ax.get_legend_handles_labels()
    ax.legend(handles=line_handles + handles, loc="upper left", bbox_to_anchor=(1.005, 1.0),
              fontsize=8, frameon=False)
    ax.set_title(f"{axis.capitalize()}: recorded reference, virtual output and every estimator")
    fig.subplots_adjust(left=0.06, right=0.80, top=0.92, bottom=0.12)
    caption = (f"{axis} over time. Black: recorded autopilot attitude; navy: the virtual output; "
               f"thin lines: each estimator ({len(shown)}). Background colour: the source the "
               "frontend chose; red band: injected fault; dotted lines with triangles: "
               "health transitions.")
    return Figure_(f"attitude_{axis}.png", f"{axis.capitalize()} over time", caption, png_bytes(fig))


def _error_stats(scored: Optional[dict], finite: np.ndarray) -> str:
    if scored and isinstance(scored.get("rms_deg"), (int, float)):
        mx = scored.get("max_deg")
        return f"summary RMS {scored['rms_deg']:.2f}" + (f", max {mx:.2f}" if isinstance(mx, (int, float)) else "")
    if finite.size:
        return f"not scored in summary; RMS over CSV rows {np.sqrt(np.mean(finite ** 2)):.2f}"
    return "no overlap with the reference"


def errors_figure(outputs: ReplayOutputs, axis: str, estimators: Sequence[Estimator], colors: Dict[str, str],
                  injections, scored: Dict[str, dict]) -> Optional[Figure_]:
    """One row per estimator of an axis: error trace over time (left) and error
    histogram (right), against the axis's reference."""
    t = outputs.time_s
    rows = []
    for est in estimators:
        err, ref_label = error_of(outputs, est)
        if err is not None:
            rows.append((est, err, ref_label))
    if not rows or len(t) == 0:
        return None
    fig, axes = _new(len(rows), 2, height=2.1, gridspec_kw={"width_ratios": (3.2, 1.0)})
    for i, (est, err, ref_label) in enumerate(rows):
        trace, hist = axes[i]
        if i:  # traces share the time axis; each histogram keeps its own error range
            trace.sharex(axes[0][0])
        color = colors.get(est.column, "#000080")
        unit = "deg" if est.unit == "deg" else "m/s"
        finite_n = int(np.isfinite(err).sum())
        trace.plot(*finite_series(t, err), color=color, linewidth=0.8,
                   marker="." if finite_n < 300 else None, markersize=3)
        trace.axhline(0.0, color="black", linewidth=0.6)
        _mark_faults(trace, injections, [], float(t[-1]))
        trace.set_xlim(float(t[0]), float(t[-1]))
        trace.set_ylabel(f"error [{unit}]")
        trace.grid(True, alpha=0.3)
        finite = err[np.isfinite(err)]
        if finite.size:
            spread = float(np.ptp(finite))
            centre = float(np.median(finite))
            # a (near-)constant error would make 60 zero-width bins
            span = (centre - 0.5, centre + 0.5) if spread < 1e-6 * max(1.0, abs(centre)) else None
            hist.hist(finite, bins=60, range=span, color=color, alpha=0.85, histtype="stepfilled")
        else:
            hist.text(0.5, 0.5, "no samples with a reference", ha="center", transform=hist.transAxes)
        hist.set_ylabel("epochs")
        hist.grid(True, alpha=0.3)
        trace.set_title(f"{est.column} \u2212 {ref_label}   ({_error_stats(scored.get(est.column), finite)}; "
                        f"{finite.size} epochs)", fontsize=9, loc="left")
    axes[-1][0].set_xlabel("autopilot time [s]")
    axes[-1][1].set_xlabel("error")
    height = fig.get_figheight()
    fig.subplots_adjust(left=0.06, right=0.98, top=1.0 - 0.35 / height, bottom=0.5 / height,
                        hspace=0.45, wspace=0.15)
    names = ", ".join(est.column for est, _, _ in rows)
    return Figure_(f"errors_{axis}.png", f"{axis.capitalize()} errors per estimator",
                   f"Error (estimate minus reference) over time (left) and its histogram (right), one row "
                   f"per estimator: {names}. Titles give the RMS and max from summary.json.",
                   png_bytes(fig), tuple(est.column for est, _, _ in rows))


def _interp_nan(values: np.ndarray) -> np.ndarray:
    ok = np.isfinite(values)
    if ok.all() or not ok.any():
        return np.nan_to_num(values)
    idx = np.arange(len(values))
    return np.interp(idx, idx[ok], values[ok])


def _sample_rate(t: np.ndarray) -> Optional[float]:
    dt = np.diff(t)
    dt = dt[np.isfinite(dt) & (dt > 0)]
    return float(1.0 / np.median(dt)) if dt.size else None


def spectrogram_figure(series, outputs: ReplayOutputs) -> Optional[Figure_]:
    """Spectrogram of the specific force before and after the pre-filter, one row per
    body axis; the bandwidth the pre-filter chose (CSV column) drawn over "after"."""
    if series is None:
        return None
    t = series.time_s
    fs = _sample_rate(t)
    if fs is None or len(t) < 64:
        return None
    nperseg = int(min(256, max(32, len(t) // 16)))
    fig, axes = _new(len(series.axes), 2, height=2.6, sharex=True, sharey=True, layout="constrained")
    bw_t, bw = finite_series(outputs.time_s, outputs.column("accel_bandwidth_hz")) \
        if outputs.column("accel_bandwidth_hz") is not None else (None, None)
    for row, a in enumerate(series.axes):
        spectra = []
        for data in (series.raw[:, row], series.filtered[:, row]):
            x = _interp_nan(np.asarray(data, dtype=float))
            f, seg_t, sxx = signal.spectrogram(x - np.mean(x), fs=fs, nperseg=nperseg,
                                               noverlap=nperseg // 2, detrend="constant")
            spectra.append(10.0 * np.log10(sxx + 1e-12))
        vmax = max(float(sp.max()) for sp in spectra)
        for col, (kind, sxx_db) in enumerate(zip(("before (raw)", "after (pre-filtered)"), spectra)):
            ax = axes[row][col]
            mesh = ax.pcolormesh(seg_t + t[0], f, sxx_db, shading="auto", cmap="viridis",
                                 vmin=vmax - 80.0, vmax=vmax)
            ax.set_title(f"accel {a} {kind}", fontsize=10)
            ax.set_ylabel("frequency [Hz]")
            if col == 1 and bw is not None:
                ax.plot(bw_t, bw, color="white", linewidth=1.0)
        fig.colorbar(mesh, ax=list(axes[row]), label="PSD [dB]")
    for ax in axes[-1]:
        ax.set_xlabel("autopilot time [s]")
        ax.set_xlim(float(t[0]), float(t[-1]))
    return Figure_("prefilter_spectrogram.png", "Accelerometer spectrum before and after the pre-filter",
                   f"Spectrogram (Hann window, {nperseg} samples at {fs:.1f} Hz; PSD in dB re "
                   "(m/s\u00b2)\u00b2/Hz, 80 dB range) of the raw (left) and pre-filtered (right) "
                   "specific force; white line: the bandwidth the pre-filter chose "
                   f"(accel_bandwidth_hz). Data: {series.origin}.", png_bytes(fig))


def bandwidth_figure(outputs: ReplayOutputs, injections) -> Optional[Figure_]:
    t = outputs.time_s
    bw = outputs.column("accel_bandwidth_hz")
    delay = outputs.column("accel_delay_s")
    present = [(n, v) for n, v in (("accel_bandwidth_hz", bw), ("accel_delay_s", delay))
               if v is not None and np.isfinite(v).any()]
    if not present or len(t) == 0:
        return None
    fig, axes = _new(height=3.0)
    ax = axes[0][0]
    lines = []
    if bw is not None:
        lines += ax.plot(*finite_series(t, bw), color="#1f77b4", linewidth=1.2, label="accel bandwidth [Hz]")
        ax.set_ylabel("bandwidth [Hz]")
    if delay is not None:
        twin = ax.twinx() if bw is not None else ax
        lines += twin.plot(*finite_series(t, delay * 1000.0), color="#ff7f0e", linewidth=1.0,
                           label="accel delay [ms]")
        twin.set_ylabel("delay [ms]")
    _mark_faults(ax, injections, [], float(t[-1]))
    ax.set_xlim(float(t[0]), float(t[-1]))
    ax.set_xlabel("autopilot time [s]")
    ax.grid(True, alpha=0.3)
    ax.legend(handles=lines, loc="upper right", fontsize=8)
    ax.set_title("Pre-filter: chosen accelerometer bandwidth over time")
    fig.subplots_adjust(left=0.06, right=0.93, top=0.88, bottom=0.16)
    return Figure_("prefilter_bandwidth.png", "Pre-filter bandwidth over time",
                   "Bandwidth the pre-filter chose (left axis) and the delay it adds (right axis).",
                   png_bytes(fig))


def health_state_spans(events: Sequence[dict], sensor: str, t0: float, t1: float):
    """[(start, end, state)] for one sensor from its transitions; 'unknown' before the first."""
    spans = []
    state, since = "unknown", t0
    for event in events:
        if event.get("sensor") != sensor:
            continue
        time = float(event["time_boot_s"])
        if time > since:
            spans.append((since, time, state))
        state, since = str(event.get("state", "unknown")), max(time, since)
    if t1 > since:
        spans.append((since, t1, state))
    return spans


def label_spans(t: np.ndarray, labels: Sequence[str], empty: str = "unknown"):
    """[(start, end, label)] runs of a per-row label column; a run ends where the next begins."""
    spans = []
    if len(t) == 0:
        return spans
    start, current = float(t[0]), labels[0] or empty
    for time, label in zip(t[1:], labels[1:]):
        label = label or empty
        if label != current:
            spans.append((start, float(time), current))
            start, current = float(time), label
    spans.append((start, float(t[-1]), current))
    return spans


def health_figure(outputs: ReplayOutputs, sensors: Sequence[str], injections) -> Optional[Figure_]:
    """Per-sensor state bars from the ``health_<sensor>`` columns when the CSV has
    them (state at every epoch), otherwise from the transitions in events.jsonl."""
    t = outputs.time_s
    if len(t) == 0:
        return None
    t0, t1 = float(t[0]), float(t[-1])
    fig, axes = _new(height=max(1.6, 0.45 * len(sensors) + 1.0))
    ax = axes[0][0]
    used = set()
    for i, sensor in enumerate(sensors):
        column = outputs.labels.get(f"health_{sensor}")
        spans = (label_spans(t, column) if column is not None
                 else health_state_spans(outputs.events, sensor, t0, t1))
        for start, end, state in spans:
            used.add(state)
            ax.broken_barh([(start, end - start)], (i - 0.4, 0.8),
                           facecolors=STATE_COLORS.get(state, "#555555"))
    for inj in injections:
        ax.axvline(inj.start_s, color="#d62728", linewidth=2.0)
        if inj.end_s is not None:
            ax.axvline(inj.end_s, color="#d62728", linewidth=1.2, linestyle="--")
    ax.set_yticks(range(len(sensors)))
    ax.set_yticklabels(sensors)
    ax.set_ylim(-0.6, len(sensors) - 0.4)
    ax.invert_yaxis()
    ax.set_xlim(t0, t1)
    ax.set_xlabel("autopilot time [s]")
    handles = [Patch(color=STATE_COLORS.get(s, "#555555"), label=s)
               for s in STATE_COLORS if s in used]
    if injections:
        handles.append(plt.Line2D([], [], color="#d62728", linewidth=2.0, label="injected fault (onset)"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=8, frameon=False)
    for event in outputs.events:
        if event.get("sensor") in sensors:
            ax.plot([event["time_boot_s"]], [list(sensors).index(event["sensor"])], marker="|",
                    color="black", markersize=14)
    ax.set_title("Health per sensor (bars: state; black ticks: transitions in events.jsonl)")
    height = fig.get_figheight()
    fig.subplots_adjust(left=0.07, right=0.86, top=1.0 - 0.45 / height, bottom=0.6 / height)
    return Figure_("health_timeline.png", "Health timeline per sensor",
                   "State of each sensor over time as the health monitor reported it "
                   "(grey = no verdict yet).", png_bytes(fig))
