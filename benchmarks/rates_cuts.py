"""Short real flights and other AHRS-loss times for ``bench_rates.py`` (issue 13).

The issue's owner scores flights of 30-72 s, some of which do not start at take-off,
with the AHRS lost at 30 % of the flight (9-22 s after the log starts). The real logs
at hand are 43-233 s long. This cuts each one at run time
(:func:`companion.testing.tlog.tlog_excerpt`, by receive time: what a ground station that
started or stopped logging late records) to its first N s (``start``) and to N s from
its middle (``mid``: the log starts in flight, the EKF starts in a turn), then replays
each cut with ``ahrs:loss@<P % of the cut's IMU span>`` and scores it like
``bench_rates.bench_real`` (from the loss + 5 s against the recorded attitude).

Beside each ``mid`` cut case, the *uncut* log is replayed with the AHRS lost at the same
autopilot time and scored on the same rows (``uncut_*``): what the late start costs,
with the flight's own difficulty taken out. A ``start`` cut's rows are those of the uncut
log with the same loss (the pipeline is causal: ``tests/test_rates_cuts.py``), so its
``uncut_*`` is its own figure; it measures the early loss, compare it with ``full``. A case is ``flagged`` when a virtual
availability is < 0.95, or a virtual RMS is > 1.5 × and > 1° above the uncut figure on
the same rows.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from companion.testing.perturb import read_frames, span
from companion.testing.tlog import tlog_excerpt

QUANTITIES = ("roll", "pitch", "heading")
#: a cut is "far above" its uncut flight beyond this ratio and margin (deg)
FLAG_RATIO, FLAG_MARGIN_DEG = 1.5, 1.0


def cut_tlog(src: Path, dst: Path, length_s: float, where: str) -> Path:
    """``src`` cut to ``length_s`` of receive time from its start or centred in it
    (``where`` = start / mid), written to ``dst``."""
    if where not in ("start", "mid"):
        raise ValueError(f"--truncate-from: 'start' or 'mid', not {where!r}")
    t0, t1 = span(read_frames(src))
    start = 0.0 if where == "start" else max(0.0, (t1 - t0 - length_s) / 2.0)
    return Path(tlog_excerpt(src, dst, start, length_s))


def _ref(cols):
    return {"roll": cols["ref_roll_deg"], "pitch": cols["ref_pitch_deg"], "yaw": cols["ref_yaw_deg"]}


def _case(br, cols, mask, ref) -> dict:
    """The figures of one case on ``mask`` rows (flat, for one printed line)."""
    s = br.score_rows(cols, mask, ref)
    out = {}
    for q in QUANTITIES:
        out[f"{q}_rms"] = s[f"virtual_{q}_rms_deg"]
        out[f"{q}_avail"] = s[f"virtual_{q}_availability"]
    for q in QUANTITIES:
        out[f"ekf_{q}_rms"] = s[f"ekf_{q}_rms_deg"]
    for q in QUANTITIES:
        out[f"{q}_ratio_to_best"] = s.get(f"ratio_{q}_virtual_to_best")
        out[f"{q}_best"] = s.get(f"best_{q}_provider")
    for q in QUANTITIES:
        out[f"{q}_sources"] = s[f"{q}_sources"]
    return out


def bench_cuts(br, out_dir: Path, config, lengths, froms, losses_pct, real_dir: Path, flights=None) -> dict:
    """Every real flight × cut (None = uncut) × loss %: one flat case each, then medians."""
    cases = []
    uncut_cache = {}
    for name, path, rate in br.real_flights(out_dir, real_dir):
        if flights and not any(f in name for f in flights):
            continue
        full_t0, full_t1 = br.flight_span_s(path)
        for length in lengths:
            for where in (("full",) if length is None else froms):
                if length is None:
                    cut = path
                else:
                    if length >= full_t1 - full_t0:
                        continue
                    cut = cut_tlog(path, out_dir / f"cut_{name}_{where}{length:g}.tlog", length, where)
                t0, t1 = br.flight_span_s(cut)
                for pct in losses_pct:
                    loss = round(pct / 100.0 * (t1 - t0), 1)
                    tag = f"{name}_{where}{'' if length is None else f'{length:g}'}_loss{pct:g}"
                    cols = br.drive(cut, out_dir / f"cut_{tag}", [f"ahrs:loss@{loss}"], config)
                    tb = cols["time_boot_s"]
                    after = (tb - tb[0]) >= loss + 5.0
                    entry = {"flight": name, "imu_hz": rate, "length": "full" if length is None else length,
                             "from": where, "loss_pct": pct, "flight_s": round(t1 - t0, 1),
                             "loss_at_s": loss, "ekf_first_value_s": br._first_value_s(cols)}
                    entry.update(_case(br, cols, after, _ref(cols)))
                    if where == "start":  # the same rows of the uncut log: a causal pipeline gives the same
                        entry.update({f"uncut_{q}_rms": entry[f"{q}_rms"] for q in QUANTITIES})
                    elif length is not None and after.any():
                        entry.update(_uncut(br, path, out_dir, config, tag, full_t0, t0 + loss,
                                            tb[after][0], tb[-1], uncut_cache))
                    entry["flagged"] = _flags(entry)
                    cases.append(entry)
    return {"cases": cases, "medians_alfa_2hz": _medians(cases, lambda c: c["flight"].startswith("alfa_")
                                                         and "10hz" not in c["flight"]),
            "medians_all": _medians(cases, lambda c: True),
            "flagged": [f"{c['flight']} {c['from']}{c['length'] if c['length'] == 'full' else format(c['length'], 'g')} loss{c['loss_pct']:g}: {', '.join(c['flagged'])}"
                        for c in cases if c["flagged"]]}


def _uncut(br, path, out_dir, config, tag, full_t0, loss_abs, row_t0, row_t1, cache) -> dict:
    """The uncut log with the AHRS lost at the same autopilot time, on the same rows."""
    loss = round(loss_abs - full_t0, 1)
    if (path, loss) not in cache:
        cache[(path, loss)] = br.drive(path, out_dir / f"uncut_{tag}", [f"ahrs:loss@{loss}"], config)
    cols = cache[(path, loss)]
    tb = cols["time_boot_s"]
    s = br.score_rows(cols, (tb >= row_t0) & (tb <= row_t1), _ref(cols))
    return {f"uncut_{q}_rms": s[f"virtual_{q}_rms_deg"] for q in QUANTITIES}


def _flags(c) -> list:
    out = [] if c["ekf_first_value_s"] is not None else ["no EKF value"]
    out += [f"{q} availability {c[f'{q}_avail']}" for q in QUANTITIES if c[f"{q}_avail"] < 0.95]
    for q in QUANTITIES:
        rms, base = c.get(f"{q}_rms"), c.get(f"uncut_{q}_rms")
        if rms is not None and base is not None and rms > FLAG_RATIO * base and rms > base + FLAG_MARGIN_DEG:
            out.append(f"{q} {rms} vs uncut {base}")
    return out


def _medians(cases, keep) -> dict:
    """Median per (length, from, loss %) group of the kept cases, and how many of them are
    flagged, have no EKF value, or are > 1.1 × the best single provider per quantity."""
    groups = {}
    for c in cases:
        if keep(c):
            groups.setdefault(f"{c['from']}{'' if c['length'] == 'full' else format(c['length'], 'g')}"
                              f"_loss{c['loss_pct']:g}", []).append(c)
    keys = [f"{q}_rms" for q in QUANTITIES] + [f"{q}_avail" for q in QUANTITIES] + [
        f"uncut_{q}_rms" for q in QUANTITIES] + ["ekf_first_value_s"]
    out = {}
    for label, group in groups.items():
        row = {"flights": len(group)}
        for k in keys:
            vals = [c[k] for c in group if c.get(k) is not None]
            if vals:
                row[k] = round(float(np.median(vals)), 3)
        row["ekf_no_value"] = sum(1 for c in group if c["ekf_first_value_s"] is None)
        for q in QUANTITIES:  # the "never worse than the best single provider by > 10 %"
            row[f"{q}_over_1.1_best"] = sum(1 for c in group if (c.get(f"{q}_ratio_to_best") or 0.0) > 1.1)
        row["flagged"] = sum(1 for c in group if c["flagged"])
        out[label] = row
    return out


def dumps(report: dict) -> str:
    """``report`` as indented JSON, with each case of ``real_cuts`` on one line."""
    import json

    cuts = report.get("real_cuts")
    if not cuts:
        return json.dumps(report, indent=1)
    lines = ",\n  ".join(json.dumps(c) for c in cuts["cases"])
    medians = {k: {label: f"@{k}@{label}@" for label in cuts[k]} for k in ("medians_alfa_2hz", "medians_all")}
    text = json.dumps(dict(report, real_cuts=dict(cuts, cases="@CASES@", **medians)), indent=1)
    for k in medians:
        for label, row in cuts[k].items():
            text = text.replace(f'"@{k}@{label}@"', json.dumps(row))
    return text.replace('"@CASES@"', "[\n  " + lines + "\n ]")
