"""``OUT/fleet.html``: the fleet trends as one self-contained page (the report's HTML
building blocks, figures as embedded PNG), one section and one figure per vehicle."""

from __future__ import annotations

from pathlib import Path
from typing import List

import matplotlib

matplotlib.use("Agg")  # files only, never a window (as the reports)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..report import html  # noqa: E402
from ..report.figures import png_bytes  # noqa: E402

FLEET_HTML = "fleet.html"


def _plot_lines(ax, flights: List[dict], kind: str, field: str, highlight: set, threshold) -> None:
    x = np.arange(len(flights))
    names = sorted({n for f in flights for n in (f.get(kind) or {})})
    for name in names:
        y = np.array([((f.get(kind) or {}).get(name) or {}).get(field) for f in flights], dtype=float)
        if np.all(np.isnan(y)):
            continue
        hot = name in highlight
        ax.plot(x, y, marker="o", ms=3, lw=2.2 if hot else 0.8, alpha=1.0 if hot else 0.45,
                label=name if hot else None, zorder=3 if hot else 2)
    if threshold is not None:
        ax.axhline(threshold, color="red", ls="--", lw=1, label=f"threshold {threshold:g}")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="upper left")


def _extrapolate(ax, figures: List[dict], kind: str, n: int) -> None:
    """The fitted line of each trending figure, on to where it meets the threshold."""
    for f in figures:
        if not f["trending"] or f["kind"] != kind:
            continue
        ahead = min(f["flights_to_threshold"] or 0.0, 20.0)
        x = np.array([0.0, n - 1 + ahead])
        y = f["fitted_last"] + f["slope_per_flight"] * (x - (n - 1))
        ax.plot(x, y, ls=":", color="black", lw=1)


def vehicle_figure(name: str, vehicle: dict) -> bytes:
    """Per flight: check |z| p95, noise ratio p95, learned σ (relative to the first
    flight), AHRS-vs-EKF and the compass offset, faults per sensor."""
    flights = [f for f in vehicle["flights"] if f["has_trend_data"]]
    hot = {f["name"] for f in vehicle["figures"] if f["trending"]}
    fig, axes = plt.subplots(5, 1, figsize=(13.0, 12.0), sharex=True)
    th = flights[-1]["thresholds"] if flights else {}
    _plot_lines(axes[0], flights, "checks", "z_p95", hot, th.get("enter_k"))
    _extrapolate(axes[0], vehicle["figures"], "check", len(flights))
    axes[0].set_ylabel("check |z| p95")
    _plot_lines(axes[1], flights, "noise", "ratio_p95", hot, th.get("noise_ratio"))
    _extrapolate(axes[1], vehicle["figures"], "noise", len(flights))
    axes[1].set_ylabel("noise / baseline p95")
    x = np.arange(len(flights))
    for check in sorted({c for f in flights for c in f["checks"]}):
        y = np.array([(f["checks"].get(check) or {}).get("sigma_median") for f in flights], dtype=float)
        ok = np.isfinite(y)
        if ok.sum() >= 2 and y[ok][0] > 0:
            axes[2].plot(x, y / y[ok][0], lw=2.2 if check in hot else 0.8,
                         alpha=1.0 if check in hot else 0.45, label=check if check in hot else None)
    axes[2].set_ylabel("learned σ / first")
    disagree = np.array([(f.get("ahrs_vs_ekf") or {}).get("residual_p95_deg") for f in flights], dtype=float)
    axes[3].plot(x, disagree, marker="o", color="black", label="AHRS vs EKF |residual| p95 [deg]")
    axes[3].set_ylabel("AHRS vs EKF [deg]")
    axes[3].legend(fontsize=7, loc="upper left")
    compass = axes[3].twinx()
    offset = np.array([(f.get("compass") or {}).get("offset_norm_gauss") for f in flights], dtype=float)
    compass.plot(x, offset * 1000.0, marker="s", color="tab:purple", label="compass hard-iron |b| [mG]")
    compass.set_ylabel("compass |b| [mG]")
    compass.legend(fontsize=7, loc="upper right")
    faults = {s for f in flights for s in f["faults"]}
    bottom = np.zeros(len(flights))
    for sensor in sorted(faults):
        counts = np.array([f["faults"].get(sensor, {}).get("count", 0) for f in flights], dtype=float)
        axes[4].bar(x, counts, bottom=bottom, alpha=0.6, label=sensor)
        bottom += counts
    axes[4].set_ylabel("suspect/failed events")
    if faults:
        axes[4].legend(fontsize=7, loc="upper left")
    axes[4].set_xlabel("flight (time order)")
    axes[4].set_xticks(x)
    axes[4].set_xticklabels([Path(f["log"]).stem for f in flights], rotation=30, fontsize=7)
    fig.suptitle(f"{name}: health figures per flight")
    return png_bytes(fig)


def _flags_table(vehicle: dict) -> str:
    rows = [html.row([html.text_cell(f["sensor"] or "no sensor"), html.text_cell(", ".join(f["evidence"])),
                      html.num_cell(f["flights_to_threshold"], 1), html.text_cell(f["reason"])], "degraded")
            for f in vehicle["flags"]]
    return html.table(["sensor", "trending figures", "flights to threshold", "why"], rows, table_id="flags")


def _flights_table(vehicle: dict) -> str:
    rows = []
    for f in vehicle["flights"]:
        faults = "; ".join(f"{s} ×{v['count']} ({', '.join(v['kinds']) or '-'})" for s, v in f["faults"].items())
        rows.append(html.row([html.text_cell(Path(f["log"]).name), html.text_cell(f["status"]),
                              html.num_cell(f["duration_s"], 1), html.text_cell(faults or "none"),
                              html.num_cell((f.get("ahrs_vs_ekf") or {}).get("residual_p95_deg"), 2),
                              html.num_cell((f.get("compass") or {}).get("offset_norm_gauss"), 3),
                              html.num_cell((f.get("compass") or {}).get("declination_deg"), 2)]))
    return html.table(["log", "status", "duration [s]", "faults (kinds)", "AHRS vs EKF p95 [deg]",
                       "compass offset [G]", "declination [deg]"], rows)


def write_fleet_html(fleet: dict, out_root: Path) -> Path:
    parts = [f"<h1>Fleet health trends: {len(fleet['vehicles'])} vehicles</h1>",
             '<p class="note">Per vehicle, flights in time order. A figure is flagged when its '
             f"Theil\u2013Sen slope over at least {fleet['min_flights']} flights is positive "
             f"({int(fleet['confidence'] * 100)} % interval) and the fit reaches the fault threshold "
             f"within {fleet['horizon_flights']} further flights; trending cross-checks are "
             "attributed to a sensor by the health monitor's isolation rule. Data: fleet.json.</p>"]
    for name, vehicle in fleet["vehicles"].items():
        parts.append(f"<h2>{html.esc(name)}</h2>")
        flagged = vehicle["flagged_sensors"]
        parts.append(f'<p class="{"problems" if flagged else "note"}">'
                     + (f"Trending towards a fault: {html.esc(', '.join(flagged))}" if flagged
                        else "No sensor trends towards a fault threshold.") + "</p>")
        if vehicle["flags"]:
            parts.append(_flags_table(vehicle))
        if any(f["has_trend_data"] for f in vehicle["flights"]):
            parts.append(f"<figure>{html.img(vehicle_figure(name, vehicle), name, f'fleet {name}')}</figure>")
        parts.append(_flights_table(vehicle))
    path = Path(out_root) / FLEET_HTML
    path.write_text(html.page("Fleet health trends", "".join(parts)), encoding="utf-8")
    return path
