"""The virtual attitude on simulated ALFA-like flights (issue 13): a grid of winds, seeds, manoeuvres.

Each grid cell is a JSBSim flight (``benchmarks/alfa_like.py``: scenario, wind speed
and direction, turbulence, seed) turned at run time into a tlog of the form of
``shared/data/real/alfa_2hz`` — RAW_IMU ~2.5 Hz with the same-time ATTITUDE just
before it, GPS_RAW_INT + GLOBAL_POSITION_INT ~4.1 Hz from the fused velocity with
position integrated from it, GPI hdg 65535, HEARTBEAT 1 Hz, no air data, no
magnetometer — replayed in-process (``bench_rates.drive``, what ``companion replay``
runs) with ``--inject ahrs:loss@<30 % of the flight>`` and scored from the loss + 5 s
against the simulator's TRUTH and against the recorded ATTITUDE (as bench_rates does
for real logs): virtual and EKF roll/pitch/heading RMS, availability, virtual RMS /
best single provider's, the sources used.

Prints a table per flight, then medians and worst cases over all flights, per
scenario and per wind speed, then one JSON document (``--json`` only the JSON).

Usage: ``python3 benchmarks/bench_alfa_like.py [--quick] [--scenarios turns,loiter]
[--winds 0,5,10,14] [--seeds 1,2] [--turbulence calm,moderate,severe] [--duration 90]
[--out DIR] [--config FILE] [--json]``. Default grid: 6 scenarios × 4 winds (0, 5,
10, 14 m/s, directions spread by seed and scenario) × 3 turbulence levels (calm,
moderate, severe: only severe brings the body rates near ALFA's, see
``gyro_rms_deg_s``) × 2 seeds = 144 flights of 90 s (≈ 165 s of CPU; 13 min wall on a
box loaded by five other jobs); ``--quick``: winds 0 and 14 m/s, moderate turbulence,
seed 1 (12 flights, ≈ 15 s of CPU).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.alfa_like import SCENARIOS, WIND_SPEEDS_M_S, alfa_like_from_tlog, source_scenario, \
    wind_from_deg  # noqa: E402
from benchmarks.bench_rates import AXES, drive, flight_span_s, score_rows  # noqa: E402
from companion.config import load_config  # noqa: E402
from companion.sim import read_truth_csv, simulate, truth_at  # noqa: E402
from companion.testing.perturb import write_tlog  # noqa: E402

QUANTITIES = [q for q, _ in AXES]
LOSS_SHARE = 0.3


def fly(name: str, wind: float, wind_from: float, turbulence: str, seed: int, duration: float,
        out_dir: Path, config) -> dict:
    """One grid cell: simulate, make it ALFA-like, replay with the AHRS lost, score."""
    label = f"{name}_w{wind:g}from{wind_from:g}_{turbulence}_s{seed}"
    heading = (seed * 53.0 + 90.0) % 360.0
    res = simulate(source_scenario(name, wind, wind_from, turbulence, heading), duration_s=duration,
                   seed=seed, out_path=out_dir / f"src_{label}.tlog")
    frames = alfa_like_from_tlog(res.tlog_path, seed)
    tlog = write_tlog(frames, out_dir / f"{label}.tlog")
    gyro = np.degrees([(f.msg.xgyro, f.msg.ygyro, f.msg.zgyro) for f in frames if f.kind == "RAW_IMU"]) / 1000.0
    t0, t1 = flight_span_s(tlog)
    loss = round(LOSS_SHARE * (t1 - t0), 1)
    cols = drive(tlog, out_dir / label, [f"ahrs:loss@{loss}"], config)
    t = cols["time_boot_s"]
    after = t - t[0] >= loss + 5.0
    truth = read_truth_csv(res.truth_path)
    ref_truth = {a: truth_at(truth, t, f"{a}_deg") for a in ("roll", "pitch", "yaw")}
    ref_recorded = {"roll": cols["ref_roll_deg"], "pitch": cols["ref_pitch_deg"], "yaw": cols["ref_yaw_deg"]}
    entry = {"scenario": name, "wind_m_s": wind, "wind_from_deg": wind_from, "turbulence": turbulence,
             "seed": seed, "flight_s": round(t1 - t0, 1), "ahrs_loss_at_s": loss,
             # ALFA-likeness: the real alfa_2hz flights have 11-14 / 8-10 / 9-11 deg/s
             "gyro_rms_deg_s": [round(float(v), 1) for v in np.sqrt(np.mean(gyro ** 2, axis=0))],
             "vs_truth": score_rows(cols, after, ref_truth),
             "vs_recorded": score_rows(cols, after, ref_recorded),
             "ekf_counters": {k: v for k, v in cols["counters"].items()
                              if k in ("resets", "long_step_reinit", "accel_updates", "gravity_updates")}}
    # the recorded ATTITUDE's own error against truth (the autopilot's AHRS, before the loss)
    rec = np.isfinite(ref_recorded["roll"]) & ~after
    entry["recorded_vs_truth_rms_deg"] = {
        q: _rms(((ref_recorded[a] - ref_truth[a] + 180.0) % 360.0 - 180.0)[rec]) for q, a in AXES}
    return label, entry


def _rms(x):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return round(float(np.sqrt(np.mean(x * x))), 3) if x.size else None


def _trio(s: dict, prefix: str) -> str:
    return "/".join("-" if s.get(f"{prefix}_{q}_rms_deg") is None else f"{s[f'{prefix}_{q}_rms_deg']:.2f}"
                    for q in QUANTITIES)


def _ratios(s: dict) -> str:
    return "/".join("-" if s.get(f"ratio_{q}_virtual_to_best") is None else f"{s[f'ratio_{q}_virtual_to_best']:.2f}"
                    for q in QUANTITIES)


def _sources(s: dict) -> str:
    return " ".join(f"{q[0]}:" + ",".join(f"{k}{v:.0%}" for k, v in list(s[f"{q}_sources"].items())[:2])
                    for q in QUANTITIES)


def print_flights(results: dict) -> None:
    print(f"{'flight':44s} {'virtual r/p/h (truth)':22s} {'ekf r/p/h (truth)':20s} {'avail':5s} "
          f"{'virt/best r/p/h':16s} {'virtual vs recorded':20s} sources (truth rows)")
    for label, e in results.items():
        s, r = e["vs_truth"], e["vs_recorded"]
        print(f"{label:44s} {_trio(s, 'virtual'):22s} {_trio(s, 'ekf'):20s} "
              f"{min(s[f'virtual_{q}_availability'] for q in QUANTITIES):5.2f} {_ratios(s):16s} "
              f"{_trio(r, 'virtual'):20s} {_sources(s)}")


def summary(entries: list) -> dict:
    """Medians and worst values of the truth scores over ``entries``."""
    out = {"flights": len(entries)}
    for ref in ("vs_truth", "vs_recorded"):
        part = {}
        for q in QUANTITIES:
            for key in (f"virtual_{q}_rms_deg", f"ekf_{q}_rms_deg", f"virtual_{q}_availability",
                        f"ratio_{q}_virtual_to_best"):
                vals = [e[ref][key] for e in entries if e[ref].get(key) is not None]
                if vals:
                    worst = min(vals) if key.endswith("availability") else max(vals)
                    part[key] = {"median": round(float(np.median(vals)), 3), "worst": worst}
            ratios = [e[ref].get(f"ratio_{q}_virtual_to_best") for e in entries]
            part[f"{q}_cases_over_1.1"] = sum(1 for x in ratios if x is not None and x > 1.1)
        out[ref] = part
    return out


def print_summary(title: str, groups: dict) -> None:
    print(f"\n{title}: median [worst] vs truth — virtual r/p/h, ekf r/p/h, availability, "
          "virt/best r/p/h (cases > 1.1); virtual vs recorded")
    for key, s in groups.items():
        t, r = s["vs_truth"], s["vs_recorded"]

        def mw(part, k):
            v = part.get(k)
            return "-" if v is None else f"{v['median']:.2f}[{v['worst']:.2f}]"
        print(f"  {key:16s} n={s['flights']:3d}  virt {'/'.join(mw(t, f'virtual_{q}_rms_deg') for q in QUANTITIES)}"
              f"  ekf {'/'.join(mw(t, f'ekf_{q}_rms_deg') for q in QUANTITIES)}"
              f"  avail {mw(t, 'virtual_roll_availability')}"
              f"  ratio {'/'.join(mw(t, f'ratio_{q}_virtual_to_best') for q in QUANTITIES)}"
              f" ({'/'.join(str(t[f'{q}_cases_over_1.1']) for q in QUANTITIES)})"
              f"  rec {'/'.join(mw(r, f'virtual_{q}_rms_deg') for q in QUANTITIES)}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="winds 0 and 14 m/s, moderate, seed 1")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS), help=f"comma list of {list(SCENARIOS)}")
    ap.add_argument("--winds", default=None, help="comma list of wind speeds, m/s (default 0,5,10,14)")
    ap.add_argument("--seeds", default=None, help="comma list of seeds (default 1,2)")
    ap.add_argument("--turbulence", default=None, help="comma list: calm,light,moderate,severe "
                                                       "(default calm,moderate,severe)")
    ap.add_argument("--duration", type=float, default=90.0, help="flight length, s (default 90)")
    ap.add_argument("--out", default=None, help="keep logs and outputs here")
    ap.add_argument("--config", default=None, help="a companion config file (TOML)")
    ap.add_argument("--json", action="store_true", help="print only the JSON document")
    args = ap.parse_args(argv)
    scenarios = args.scenarios.split(",")
    unknown = [s for s in scenarios if s not in SCENARIOS]
    if unknown:
        ap.error(f"unknown scenario(s) {unknown}; known: {list(SCENARIOS)}")
    winds = [float(w) for w in args.winds.split(",")] if args.winds else \
        ([0.0, 14.0] if args.quick else list(WIND_SPEEDS_M_S))
    seeds = [int(s) for s in args.seeds.split(",")] if args.seeds else ([1] if args.quick else [1, 2])
    turbs = args.turbulence.split(",") if args.turbulence else (["moderate"] if args.quick else
                                                                 ["calm", "moderate", "severe"])
    duration = args.duration
    out_dir = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_alfa_like_"))
    out_dir.mkdir(parents=True, exist_ok=True)
    config = load_config(args.config)
    t_start = time.perf_counter()
    results, failures = {}, {}
    for seed in seeds:
        for turb in turbs:
            for name in scenarios:
                for wind in winds:  # the direction from the wind's value, not its place in --winds
                    k = WIND_SPEEDS_M_S.index(wind) if wind in WIND_SPEEDS_M_S else round(10 * wind)
                    wind_from = wind_from_deg(seed, k + list(SCENARIOS).index(name))
                    try:
                        label, entry = fly(name, wind, wind_from, turb, seed, duration, out_dir, config)
                        results[label] = entry
                    except Exception as exc:  # a flight the simulator cannot fly is reported, not hidden
                        failures[f"{name}_w{wind:g}_{turb}_s{seed}"] = f"{type(exc).__name__}: {exc}"
    entries = list(results.values())
    groups = {"all": summary(entries)}
    by_scenario = {n: summary([e for e in entries if e["scenario"] == n]) for n in scenarios
                   if any(e["scenario"] == n for e in entries)}
    by_wind = {f"wind {w:g} m/s": summary([e for e in entries if e["wind_m_s"] == w]) for w in winds
               if any(e["wind_m_s"] == w for e in entries)}
    by_turb = {t: summary([e for e in entries if e["turbulence"] == t]) for t in turbs
               if any(e["turbulence"] == t for e in entries)}
    report = {"benchmark": "alfa_like", "out": str(out_dir), "duration_s": duration,
              "grid": {"scenarios": scenarios, "winds_m_s": winds, "seeds": seeds, "turbulence": turbs},
              "summary": groups, "by_scenario": by_scenario, "by_wind": by_wind, "by_turbulence": by_turb,
              "flights": results, "not_flown": failures,
              "wall_s": round(time.perf_counter() - t_start, 1)}
    if not args.json:
        print_flights(results)
        print_summary("all flights", groups)
        print_summary("per scenario", by_scenario)
        print_summary("per wind", by_wind)
        print_summary("per turbulence", by_turb)
        if failures:
            print("\nnot flown:", json.dumps(failures, indent=1))
        print()
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
