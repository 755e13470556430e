"""Real logs as they come from the field (issues 13/14): perturbed, replayed, scored.

From every real log at hand (``../shared/data/real``: the 10 Hz ArduPlane tlog and
the ten ``alfa_2hz`` flights) this derives at run time, with a fixed seed
(``companion.testing.perturb``; nothing is written outside a temporary folder):

* timing: receive-time jitter ±20 / ±150 ms (records in file order), the same
  ±150 ms with the frames re-sorted by it (frames of one stream overtake each
  other), GPS streams 100-300 ms late, every
  frame twice (a GCS recording two links), dropouts of all telemetry (2, 5, 10 s),
  30 s without GPS;
* rates (10 Hz log only): IMUs thinned to 4 or 2 Hz, GPS and ATTITUDE/AHRS2/AHRS3
  to 1 Hz (non-integer ratios);
* missing sensors: magnetometer fields zeroed, SCALED_PRESSURE, VFR_HUD,
  SCALED_IMU2 removed (10 Hz log), GLOBAL_POSITION_INT removed (all);
* vehicle type: HEARTBEAT rewritten to MAV_TYPE_QUADROTOR (all), and a
  copter-like stream at rest at 1-3 Hz with jittered gaps built from the 10 Hz
  log's messages and its IMU noise held level (300 s).

Each variant is replayed with ``companion.replay.replay_log`` (what ``companion
replay`` runs) twice: clean — 'failed'/'suspect' transitions per sensor and their
reasons (``events.jsonl``), the share of rows with a virtual roll, pitch and
heading, the EKF's first estimate, the bad input counted in ``summary.json`` — and
with ``--inject ahrs:loss@<30 % of the IMU span>``: virtual and EKF roll/pitch/
heading RMS from the loss + 5 s against the *original* log's recorded ATTITUDE
(interpolated at the row times, so a thinned ATTITUDE stream does not thin the
reference), scored by ``bench_rates.score_rows``.

Prints one JSON document, then a table per variant and the worst cases, and the
targets: 0 'failed' on clean replays (except the sensor a variant removes: 30 s
without GPS is a GPS failure), median over the alfa_2hz flights of virtual roll
and pitch ≤ 3°, heading ≤ 5°, availability ≥ 0.95, no crash, duplicated/late input
counted.

Usage: ``python3 benchmarks/bench_robust.py [--logs SUBSTR,...] [--variants NAME,...]
[--no-inject] [--seed 17] [--out DIR] [--config FILE]``.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
import tempfile
import time
import traceback
import zlib
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.bench_rates import _first_value_s, _read_csv, flight_span_s, score_rows  # noqa: E402
from benchmarks.real_data import alfa_tlog, real_data_dir  # noqa: E402
from companion.config import load_config  # noqa: E402
from companion.replay import replay_log  # noqa: E402
from companion.testing import perturb as P  # noqa: E402

AHRS_TYPES = ("ATTITUDE", "AHRS2", "AHRS3")
GPS = P.GPS_TYPES
ALL, TEN_HZ = "all", "10hz"
#: name -> (logs it applies to, transform(frames, rng), sensors it takes away:
#: a 'failed' verdict on those is the right answer, not a false alarm)
VARIANTS = {
    "clean": (ALL, lambda f, r: f, ()),
    "jitter_20ms": (ALL, lambda f, r: P.jitter(f, r, 0.02), ()),
    "jitter_150ms": (ALL, lambda f, r: P.jitter(f, r, 0.15), ()),
    "reordered_150ms": (ALL, lambda f, r: P.jitter(f, r, 0.15, reorder=True), ()),
    "gps_late_100_300ms": (ALL, lambda f, r: P.streams_late(f, r, GPS, 0.1, 0.3), ()),
    "duplicated_frames": (ALL, lambda f, r: P.duplicated(f, r), ()),
    "dropouts_2_5_10s": (ALL, lambda f, r: P.dropouts(f, [(0.25, 2.0), (0.5, 5.0), (0.75, 10.0)]), ()),
    "gps_loss_30s": (ALL, lambda f, r: P.dropouts(f, [(0.4, 30.0)], kinds=GPS), ("gps",)),
    "rates_imu4_gps1_att1": (TEN_HZ, lambda f, r: P.thinned(f, dict(
        {k: 4.0 for k in P.IMU_TYPES}, **{k: 1.0 for k in GPS + AHRS_TYPES})), ()),
    "rates_imu2_gps1_att1": (TEN_HZ, lambda f, r: P.thinned(f, dict(
        {k: 2.0 for k in P.IMU_TYPES}, **{k: 1.0 for k in GPS + AHRS_TYPES})), ()),
    "mag_zeroed": (TEN_HZ, lambda f, r: P.zero_mag(f), ()),
    "no_scaled_pressure": (TEN_HZ, lambda f, r: P.removed(f, ["SCALED_PRESSURE"]), ()),
    "no_vfr_hud": (TEN_HZ, lambda f, r: P.removed(f, ["VFR_HUD"]), ()),
    "no_scaled_imu2": (TEN_HZ, lambda f, r: P.removed(f, ["SCALED_IMU2"]), ()),
    "no_global_position_int": (ALL, lambda f, r: P.removed(f, ["GLOBAL_POSITION_INT"]), ()),
    "quadrotor_heartbeat": (ALL, lambda f, r: P.vehicle_type(f, P.MAV_TYPE_QUADROTOR), ()),
    "copter_at_rest": (TEN_HZ, lambda f, r: P.copter_at_rest(f, r), ()),
}
#: variants without a flight to score the virtual attitude on
NO_SCORING = ("copter_at_rest",)
TARGETS = {"roll": 3.0, "pitch": 3.0, "heading": 5.0}


def logs_at_hand(real_dir: Path):
    out = []
    ten = real_dir / alfa_tlog().name
    if ten.exists():
        out.append(("alfa_10hz", ten, TEN_HZ))
    out += [(p.stem, p, "2hz") for p in sorted((real_dir / "alfa_2hz").glob("*.tlog"))]
    return out


def recorded_attitude(frames):
    """(t, roll, pitch, unwrapped yaw) of the original log's ATTITUDE, deg, by autopilot time."""
    rows = sorted((f.msg.time_boot_ms * 1e-3, f.msg.roll, f.msg.pitch, f.msg.yaw)
                  for f in frames if f.kind == "ATTITUDE")
    a = np.array(rows, float)
    return a[:, 0], np.degrees(a[:, 1]), np.degrees(a[:, 2]), np.degrees(np.unwrap(a[:, 3]))


def reference_at(ref, t):
    """The recorded attitude at row times ``t`` (NaN outside the recording)."""
    rt = ref[0]
    inside = (t >= rt[0]) & (t <= rt[-1])
    out = {}
    for axis, values in zip(("roll", "pitch", "yaw"), ref[1:]):
        v = np.interp(t, rt, values)
        v[~inside] = np.nan
        out[axis] = v
    return out


def transitions(events_path: Path, sensors_taken=()):
    """'failed'/'suspect' transitions per sensor, with their reasons."""
    failed, suspect, reasons, expected, link = Counter(), Counter(), Counter(), Counter(), []
    for line in events_path.read_text().splitlines():
        e = json.loads(line)
        if e.get("sensor") == "link":
            link.append(e.get("state"))
        if e.get("state") not in ("failed", "suspect"):
            continue
        if e["state"] == "failed" and e["sensor"] in sensors_taken:
            expected[e["sensor"]] += 1
            continue
        (failed if e["state"] == "failed" else suspect)[e["sensor"]] += 1
        reasons[f"{e['sensor']} {e['state']}: {e['reason'][:90]}"] += 1
    return {"failed": dict(failed), "suspect": dict(suspect), "expected_failed": dict(expected),
            "link": link, "reasons": [f"{n}x {r}" for r, n in reasons.most_common(6)]}


def bad_input(summary: dict) -> dict:
    """What the replay counted as bad or odd input (decoder and time base)."""
    decode = summary.get("decode") or {}
    out = {"bad_frames": summary.get("bad_frames", 0), "read_errors": summary.get("read_errors", 0)}
    out.update({f"rejected.{k}": v for k, v in (decode.get("rejected") or {}).items()})
    out["decode.duplicate_frames"] = decode.get("duplicate_frames", 0)
    out.update({f"timebase.{k}": v for k, v in ((summary.get("pipeline") or {}).get("timebase") or {}).items()})
    return {k: v for k, v in out.items() if v}


def availability(cols) -> float:
    ok = np.isfinite(cols["roll_deg"]) & np.isfinite(cols["pitch_deg"]) & np.isfinite(cols["heading_deg"])
    return round(float(ok.mean()), 3) if ok.size else 0.0


def run_variant(name, frames, variant, out_dir: Path, seed: int, config, inject: bool, ref) -> dict:
    scope, transform, taken = VARIANTS[variant]
    rng = random.Random(seed * 1_000_003 + zlib.crc32(f"{name}/{variant}".encode()))
    entry = {}
    try:
        path = P.write_tlog(transform(list(frames), rng), out_dir / f"{name}__{variant}.tlog")
        summary = replay_log(path, out_dir / f"{name}__{variant}", config=config)
        cols = _read_csv(out_dir / f"{name}__{variant}" / "estimates.csv")
        entry.update(transitions(out_dir / f"{name}__{variant}" / "events.jsonl", taken))
        entry["availability"] = availability(cols)
        entry["ekf_first_value_s"] = _first_value_s(cols)
        entry["bad_input"] = bad_input(summary)
        entry["component_errors"] = summary.get("component_errors") or {}
        if inject and variant not in NO_SCORING:
            t0, t1 = flight_span_s(path)
            loss = round(0.3 * (t1 - t0), 1)
            run_dir = out_dir / f"{name}__{variant}__ahrs_loss"
            replay_log(path, run_dir, [f"ahrs:loss@{loss}"], config=config)
            cols = _read_csv(run_dir / "estimates.csv")
            t = cols["time_boot_s"]
            mask = (t - t[0]) >= loss + 5.0
            scores = score_rows(cols, mask, reference_at(ref, t))
            entry["ahrs_loss_at_s"] = loss
            entry.update({k: v for k, v in scores.items() if k.startswith(("virtual_", "ekf_"))
                          or k.endswith("_sources")})
            entry["ekf_first_value_s_injected"] = _first_value_s(cols)
    except Exception as exc:  # a crash is a finding, not the end of the benchmark
        entry["crash"] = f"{type(exc).__name__}: {exc}"
        entry["traceback"] = traceback.format_exc(limit=4)
    return entry


def per_variant(results: dict) -> dict:
    """Sums and medians over the logs, per variant."""
    table = {}
    for variant in VARIANTS:
        rows = {log: r[variant] for log, r in results.items() if variant in r}
        if not rows:
            continue
        alfa = [e for log, e in rows.items() if log != "alfa_10hz" and "crash" not in e]
        line = {"logs": len(rows),
                "failed": sum(sum(e.get("failed", {}).values()) for e in rows.values()),
                "suspect": sum(sum(e.get("suspect", {}).values()) for e in rows.values()),
                "crashes": sum(1 for e in rows.values() if "crash" in e),
                "min_availability": min((e.get("availability", 0.0) for e in rows.values()), default=None)}
        for q in ("roll", "pitch", "heading"):
            vals = [e.get(f"virtual_{q}_rms_deg") for e in alfa]
            vals = [v for v in vals if v is not None]
            line[f"alfa_median_{q}"] = round(float(np.median(vals)), 2) if vals else None
            ten = rows.get("alfa_10hz", {}).get(f"virtual_{q}_rms_deg")
            line[f"10hz_{q}"] = ten
            line[f"min_{q}_availability_after_loss"] = min(
                (e[f"virtual_{q}_availability"] for e in rows.values() if f"virtual_{q}_availability" in e),
                default=None)
        firsts = [e.get("ekf_first_value_s") for e in rows.values()]
        line["ekf_first_value_s_max"] = max((v for v in firsts if v is not None), default=None)
        line["ekf_never"] = sum(1 for v in firsts if v is None)
        table[variant] = line
    return table


def worst_cases(results: dict, n: int = 12) -> list:
    cases = []
    for log, variants in results.items():
        for variant, e in variants.items():
            if "crash" in e:
                cases.append((1e9, f"{log} / {variant}: CRASH {e['crash']}"))
            nf = sum(e.get("failed", {}).values())
            if nf:
                cases.append((1e6 * nf, f"{log} / {variant}: {nf} failed: {'; '.join(e['reasons'][:3])}"))
            for q in ("roll", "pitch", "heading"):
                v = e.get(f"virtual_{q}_rms_deg")
                if v is not None and v > TARGETS[q]:
                    cases.append((v, f"{log} / {variant}: virtual {q} {v:.2f} deg RMS after the AHRS loss "
                                     f"(ekf {e.get(f'ekf_{q}_rms_deg')}, sources {e.get(f'{q}_sources')})"))
    return [text for _, text in sorted(cases, key=lambda c: -c[0])[:n]]


def targets(table: dict, results: dict) -> dict:
    out = {"zero_failed_on_clean_replays": all(v["failed"] == 0 for v in table.values()),
           "no_crash": all(v["crashes"] == 0 for v in table.values()),
           "availability_ge_0.95": all((v["min_availability"] or 0) >= 0.95 for v in table.values()
                                       if v["min_availability"] is not None)}
    for q, limit in TARGETS.items():
        meds = [v[f"alfa_median_{q}"] for v in table.values() if v[f"alfa_median_{q}"] is not None]
        out[f"alfa_median_{q}_le_{limit:g}deg"] = bool(meds) and max(meds) <= limit
    dup = [e.get("bad_input", {}).get("decode.duplicate_frames", 0) + e.get("bad_input", {}).get("timebase.duplicate", 0)
           for r in results.values() for k, e in r.items() if k == "duplicated_frames"]
    out["duplicates_counted"] = bool(dup) and all(d > 0 for d in dup)
    return out


def print_table(table: dict) -> None:
    head = ("variant", "logs", "failed", "susp", "crash", "avail", "alfa r/p/h med", "10hz r/p/h",
            "ekf1st max")
    print("\n" + " | ".join(head))
    for variant, v in table.items():
        def trio(prefix):
            vals = [v.get(f"{prefix}{q}") for q in ("roll", "pitch", "heading")]
            return "/".join("-" if x is None else f"{x:.2f}" for x in vals)
        print(" | ".join(str(x) for x in (
            variant, v["logs"], v["failed"], v["suspect"], v["crashes"], v["min_availability"],
            trio("alfa_median_"), trio("10hz_"), v["ekf_first_value_s_max"])))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--real-dir", default=str(real_data_dir()))
    ap.add_argument("--logs", default=None, help="comma list of substrings of the log names")
    ap.add_argument("--variants", default=None, help="comma list of variant names: " + ", ".join(VARIANTS))
    ap.add_argument("--no-inject", action="store_true", help="clean replays only (no AHRS-loss scoring)")
    ap.add_argument("--seed", type=int, default=17)
    ap.add_argument("--out", default=None, help="keep the perturbed logs and outputs here")
    ap.add_argument("--config", default=None, help="a companion config file (TOML)")
    args = ap.parse_args(argv)
    out_dir = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_robust_"))
    out_dir.mkdir(parents=True, exist_ok=True)
    config = load_config(args.config)
    wanted = args.variants.split(",") if args.variants else list(VARIANTS)
    unknown = [v for v in wanted if v not in VARIANTS]
    if unknown:
        ap.error(f"unknown variant(s) {unknown}; known: {', '.join(VARIANTS)}")
    logs = logs_at_hand(Path(args.real_dir))
    if args.logs:
        logs = [x for x in logs if any(s in x[0] for s in args.logs.split(","))]
    if not logs:
        raise SystemExit(f"no real logs found in {args.real_dir}")
    wall0, cpu0 = time.perf_counter(), time.process_time()
    results = {}
    for name, path, kind in logs:
        frames = P.read_frames(path)
        ref = recorded_attitude(frames)
        results[name] = {}
        for variant in wanted:
            if VARIANTS[variant][0] == TEN_HZ and kind != TEN_HZ:
                continue
            results[name][variant] = run_variant(name, frames, variant, out_dir, args.seed, config,
                                                 not args.no_inject, ref)
            print(f"# {name} / {variant}: {json.dumps({k: results[name][variant].get(k) for k in ('failed', 'suspect', 'availability', 'virtual_roll_rms_deg', 'virtual_pitch_rms_deg', 'virtual_heading_rms_deg', 'crash')})}",
                  file=sys.stderr, flush=True)
    table = per_variant(results)
    report = {"benchmark": "robust", "seed": args.seed, "out": str(out_dir),
              "config": args.config, "logs": [x[0] for x in logs], "variants": results, "table": table,
              "worst": worst_cases(results), "targets": targets(table, results),
              "wall_s": round(time.perf_counter() - wall0, 1), "cpu_s": round(time.process_time() - cpu0, 1)}
    print(json.dumps(report, indent=1))
    print_table(table)
    print("\nworst cases:")
    for line in report["worst"]:
        print("  " + line)
    print("\ntargets: " + json.dumps(report["targets"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
