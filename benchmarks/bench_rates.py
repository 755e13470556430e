"""The virtual attitude at any IMU rate (issue 13): real flights and a simulated rate sweep.

Prints one JSON document with

* ``real``: every real flight at hand — the 10 Hz ArduPlane tlog, the same log
  decimated at run time to 5 and 2.5 Hz (IMU and ATTITUDE streams together, each
  at most that rate), and every ``alfa_2hz/*.tlog`` — replayed with
  ``--inject ahrs:loss@<30 % of the flight>`` and scored against the recorded
  attitude from the loss + 5 s: virtual roll/pitch/heading RMS, availability, the
  share of rows per source, the EKF's own RMS on the same rows, plus the medians
  over the 2.5 Hz flights (the issue's targets: ≤ 3° roll/pitch, ≤ 5° heading,
  availability ≥ 0.95).
* ``sim``: the JSBSim ``rate_sweep`` flight (moderate turbulence, 150 s) at IMU
  rates 2.5-250 Hz, with and without the low-RPM vibration, with ``[prefilter]
  enabled = false`` and true, the same AHRS loss: EKF and virtual RMS against the
  simulator's truth (``companion.truth_scoring``) from the loss + 5 s (issue
  targets at 10-250 Hz: ≤ 1° roll/pitch, ≤ 3° heading).
* ``sigma``: per provider with a σ (the EKF from ``diagnostics["ekf"]
  ["attitude_sigma_rad"]``, the analytical estimators from ``diagnostics
  ["estimators"][name]["sigma_rad"]``) the share of |error| within 1σ and 2σ
  (0.683 / 0.954 if honest), pooled over the real flights (vs the recorded
  attitude) and over the simulated flights (vs truth).

The pipeline is driven in-process (``companion.chain.SampleChain`` +
``companion.outputs.ReplayWriter``, i.e. what ``companion replay`` runs) so the
σ in the diagnostics can be read; estimates.csv is written as by a replay.

Usage: ``python3 benchmarks/bench_rates.py [--quick] [--out DIR] [--only real,sim]
[--config FILE] [--rates 10,50] [--turbulence calm,moderate]
[--truncate full,30,45,60] [--truncate-from start,mid] [--loss-at 10,30,50,70]``.
With any of the last three, ``real`` becomes ``real_cuts`` (``rates_cuts.py``): every
real flight cut at run time to its first N s and/or N s from its middle, the AHRS lost
at P % of the cut, one line per case, medians per (cut, loss %) group, the uncut log
with the loss at the same time on the same rows beside each cut, and the flagged cases. ``--quick``:
2.5/10/50/250 Hz, no vibration variant, 120 s. Every simulated flight carries the
scenario's scheduler and link jitter (``[telemetry] sample_jitter_s``, ``link_jitter_s``).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import struct
import sys
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.config import load_config  # noqa: E402
from companion.inject import parse_injections  # noqa: E402
from companion.outputs import ReplayWriter  # noqa: E402
from companion.chain import SampleChain  # noqa: E402
from companion.sim import load_scenario, simulate  # noqa: E402
from companion.truth_scoring import score_against_truth  # noqa: E402

def _real_dir() -> Path:
    """../shared/data/real beside the checkout (or beside a worktree's parents)."""
    for base in ROOT.parents:
        if (base / "shared" / "data" / "real").is_dir():
            return base / "shared" / "data" / "real"
    return ROOT.parent / "shared" / "data" / "real"


REAL_DIR = _real_dir()
ALFA_10HZ = REAL_DIR / "alfa_carbonZ_2018-07-18-15-53-31_engine_failure.tlog"
ALFA_2HZ = REAL_DIR / "alfa_2hz"
RATES = (2.5, 5.0, 10.0, 25.0, 50.0, 100.0, 250.0)
QUICK_RATES = (2.5, 10.0, 50.0, 250.0)
AXES = (("roll", "roll"), ("pitch", "pitch"), ("heading", "yaw"))
EKF_COLUMNS = {"roll": "ekf_roll_deg", "pitch": "ekf_pitch_deg", "yaw": "ekf_yaw_deg"}
#: single providers per quantity (estimates.csv columns) for "virtual vs best single provider"
PROVIDER_COLUMNS = {
    "roll": ("ekf_roll_deg", "roll_track_rate_deg", "roll_yaw_rate_deg", "roll_mag_heading_rate_deg",
             "roll_gravity_deg"),
    "pitch": ("ekf_pitch_deg", "pitch_accel_deg", "pitch_fpa_aoa_deg", "pitch_gravity_deg"),
    "heading": ("ekf_yaw_deg", "heading_gps_wind_deg", "heading_mag_deg", "heading_gps_course_deg"),
}
#: messages thinned by decimate_tlog: the IMUs and the recorded attitude
DECIMATED_TYPES = ("RAW_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3", "ATTITUDE",
                   "ATTITUDE_QUATERNION", "AHRS2", "AHRS3")


def _wrap_deg(x):
    return (np.asarray(x, float) + 180.0) % 360.0 - 180.0


def _rms(x):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return round(float(np.sqrt(np.mean(x * x))), 3) if x.size else None


# ------------------------------------------------------------------ inputs
def decimate_tlog(src: Path, dst: Path, rate_hz: float) -> Path:
    """Copy a tlog keeping IMU and attitude messages at most ``rate_hz`` (by the
    autopilot's own time stamp), everything else as is — what a ground station
    records with lower stream rates."""
    from pymavlink import mavutil

    mavutil.set_dialect("ardupilotmega")
    conn = mavutil.mavlogfile(str(src), robust_parsing=True)
    last = {}
    period = 1.0 / rate_hz
    with open(dst, "wb") as out:
        while True:
            msg = conn.recv_msg()
            if msg is None:
                break
            kind = msg.get_type()
            if kind == "BAD_DATA":
                continue
            if kind in DECIMATED_TYPES:
                t = (getattr(msg, "time_usec", None) or 0) * 1e-6 or getattr(msg, "time_boot_ms", 0) * 1e-3
                if kind in last and 0.0 <= t - last[kind] < 0.9 * period:
                    continue
                last[kind] = t
            out.write(struct.pack(">Q", int(round(msg._timestamp * 1e6))) + msg.get_msgbuf())
    conn.close()
    return dst


def _samples(path: Path):
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log

    source = open_log(path)
    decoder = Decoder()
    for msg, log_time in source:
        yield from decoder.decode(msg, log_time)
    source.close()


def flight_span_s(path: Path) -> tuple:
    """(first, last) autopilot time of the IMU samples, s."""
    from companion.samples import ImuSample

    times = [s.time_s for s in _samples(path) if isinstance(s, ImuSample) and math.isfinite(s.time_s)]
    return min(times), max(times)


# --------------------------------------------------------------- pipeline
def drive(path: Path, out_dir: Path, injections=(), config=None, samples=None) -> dict:
    """Replay ``path`` in-process (or its decoded ``samples``, e.g. altered by a
    probe); returns estimates.csv's columns plus, per row, each provider's σ from the
    diagnostics (rad)."""
    config = config or load_config()
    box = {}
    chain = SampleChain(config, parse_injections(list(injections)),
                        on_reference=lambda s: box["w"].add_reference(s))
    writer = ReplayWriter(out_dir, chain.core.registry, chain.core.label_names)
    box["w"] = writer
    axis_of = {c.name: c.reference for c in chain.core.registry if c.reference in ("roll", "pitch", "yaw")}
    sigmas = []

    def keep(snap):
        writer.add_snapshot(snap)
        diag = snap.diagnostics
        row = {}
        ekf_sigma = (diag.get("ekf") or {}).get("attitude_sigma_rad")
        if ekf_sigma:
            row.update(ekf_roll=ekf_sigma[0], ekf_pitch=ekf_sigma[1], ekf_yaw=ekf_sigma[2])
        for name, entry in (diag.get("estimators") or {}).items():
            if name in axis_of and entry.get("sigma_rad") is not None:
                row[name] = entry["sigma_rad"]
        sigmas.append(row)

    try:
        for sample in (_samples(path) if samples is None else samples):
            for snap in chain.push(sample):
                keep(snap)
        for snap in chain.flush():
            keep(snap)
    finally:
        writer.close()
    cols = _read_csv(out_dir / "estimates.csv")
    n = len(cols["time_boot_s"])
    cols["sigma"] = {name: np.array([r.get(name, math.nan) for r in sigmas[:n]], float)
                     for name in ["ekf_roll", "ekf_pitch", "ekf_yaw"] + list(axis_of)}
    cols["axis_of"] = dict(axis_of, ekf_roll="roll", ekf_pitch="pitch", ekf_yaw="yaw")
    cols["channels"] = list(chain.core.registry)
    ekf = next(c for c in chain.core.components if c.name == "ekf")
    cols["counters"] = ekf.diagnostics().get("counters") or {}
    return cols


def _read_csv(path: Path) -> dict:
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = list(reader)
    out = {}
    for i, name in enumerate(header):
        vals = [r[i] if i < len(r) else "" for r in rows]
        if name.endswith("_source") or name.startswith("health_"):
            out[name] = np.array(vals, dtype=object)
        else:
            out[name] = np.array([float(v) if v else math.nan for v in vals], float)
    return out


# ----------------------------------------------------------------- scoring
def score_rows(cols: dict, mask: np.ndarray, ref: dict) -> dict:
    """Virtual and EKF RMS against ``ref`` (deg arrays per axis) on ``mask`` rows."""
    out = {}
    for quantity, axis in AXES:
        for label, column in (("virtual", f"{quantity}_deg"), ("ekf", EKF_COLUMNS[axis])):
            err = _wrap_deg(cols[column] - ref[axis])[mask]
            out[f"{label}_{quantity}_rms_deg"] = _rms(err)
        out[f"virtual_{quantity}_availability"] = round(float(np.isfinite(cols[f"{quantity}_deg"][mask]).mean()), 3)
        out.update(best_single(cols, mask, ref, quantity, axis))
        src = Counter(cols[f"{quantity}_source"][mask])
        total = max(sum(src.values()), 1)
        out[f"{quantity}_sources"] = {k or "none": round(v / total, 3) for k, v in src.most_common()}
    return out


def best_single(cols: dict, mask: np.ndarray, ref: dict, quantity: str, axis: str) -> dict:
    """The best single provider on the virtual output's rows (it must cover ≥ 90 % of
    them, as in bench_estimators) and virtual RMS / its RMS on the rows both have."""
    virt = _wrap_deg(cols[f"{quantity}_deg"] - ref[axis])[mask]
    best = None
    for column in PROVIDER_COLUMNS[quantity]:
        if column not in cols:
            continue
        err = _wrap_deg(cols[column] - ref[axis])[mask]
        ok = np.isfinite(err) & np.isfinite(virt)
        if not ok.any() or ok.sum() < 0.9 * np.isfinite(virt).sum():
            continue
        rp, rv = _rms(err[ok]), _rms(virt[ok])
        if best is None or rp < best[1]:
            best = (column[:-4], rp, rv)
    if best is None:
        return {f"best_{quantity}_provider": None}
    return {f"best_{quantity}_provider": best[0], f"best_{quantity}_rms_deg": best[1],
            f"ratio_{quantity}_virtual_to_best": round(best[2] / best[1], 3) if best[1] else None}


def sigma_errors(cols: dict, mask: np.ndarray, ref: dict, pool: dict) -> None:
    """Append |error|/σ per provider to ``pool`` (name -> list of arrays)."""
    for name, sigma in cols["sigma"].items():
        axis = cols["axis_of"][name]
        column = f"{name}_deg"
        if column not in cols:
            continue
        err = np.radians(_wrap_deg(cols[column] - ref[axis]))
        z = np.abs(err) / sigma
        ok = mask & np.isfinite(z) & (sigma > 0)
        if ok.any():
            pool[name].append(z[ok])


def sigma_table(pool: dict) -> dict:
    out = {}
    for name, parts in sorted(pool.items()):
        z = np.concatenate(parts)
        out[name] = {"within_1sigma": round(float(np.mean(z <= 1.0)), 3),
                     "within_2sigma": round(float(np.mean(z <= 2.0)), 3),
                     "median_abs_z": round(float(np.median(z)), 2), "rows": int(z.size)}
    return out


# ------------------------------------------------------------------- parts
def real_flights(out_dir: Path, real_dir: Path = REAL_DIR):
    flights = []
    alfa_10hz = real_dir / ALFA_10HZ.name
    if alfa_10hz.exists():
        flights.append(("alfa_10hz", alfa_10hz, 10.0))
        for rate in (5.0, 2.5):
            dst = decimate_tlog(alfa_10hz, out_dir / f"alfa_10hz_to_{rate:g}hz.tlog", rate)
            flights.append((f"alfa_10hz_to_{rate:g}hz", dst, rate))
    for path in sorted((real_dir / ALFA_2HZ.name).glob("*.tlog")):
        flights.append((path.stem, path, 2.5))
    return flights


def bench_real(out_dir: Path, config, pool: dict, real_dir: Path = REAL_DIR, flights=None) -> dict:
    results = {}
    for name, path, rate in real_flights(out_dir, real_dir):
        if flights and not any(f in name for f in flights):
            continue
        t0, t1 = flight_span_s(path)
        loss = round(0.3 * (t1 - t0), 1)
        cols = drive(path, out_dir / f"real_{name}", [f"ahrs:loss@{loss}"], config)
        t = cols["time_boot_s"] - cols["time_boot_s"][0]
        ref = {"roll": cols["ref_roll_deg"], "pitch": cols["ref_pitch_deg"], "yaw": cols["ref_yaw_deg"]}
        after = t >= loss + 5.0
        entry = {"imu_hz": rate, "flight_s": round(t1 - t0, 1), "ahrs_loss_at_s": loss}
        entry.update(score_rows(cols, after, ref))
        whole = np.isfinite(ref["roll"])
        entry["ekf_whole_flight"] = {f"{a}_rms_deg": _rms(_wrap_deg(cols[c] - ref[a])[whole])
                                     for a, c in EKF_COLUMNS.items()}
        entry["ekf_first_value_s"] = _first_value_s(cols)
        entry["ekf_counters"] = {k: v for k, v in cols["counters"].items()
                                 if k in ("resets", "long_step_reinit", "accel_updates", "gravity_updates")}
        sigma_errors(cols, np.isfinite(ref["roll"]), ref, pool)
        results[name] = entry
    low = [e for n, e in results.items() if e["imu_hz"] == 2.5 and n.startswith("alfa_") and "10hz" not in n]
    if low:
        results["median_alfa_2hz"] = {
            k: round(float(np.median([e[k] for e in low if e[k] is not None])), 3)
            for k in ("virtual_roll_rms_deg", "virtual_pitch_rms_deg", "virtual_heading_rms_deg",
                      "virtual_roll_availability", "ekf_roll_rms_deg", "ekf_pitch_rms_deg",
                      "ekf_heading_rms_deg")}
    flights = [e for n, e in results.items() if "imu_hz" in e]
    ratios = {q: [e[f"ratio_{q}_virtual_to_best"] for e in flights
                  if e.get(f"ratio_{q}_virtual_to_best") is not None] for q, _ in AXES}
    results["ratio_virtual_to_best_all_real"] = {
        q: {"median": round(float(np.median(r)), 3), "max": max(r),
            "cases_over_1.1": sum(1 for x in r if x > 1.1), "cases": len(r)}
        for q, r in ratios.items() if r}
    results["min_availability_all_real"] = {
        q: min(e[f"virtual_{q}_availability"] for e in flights)
        for q, _ in AXES}
    return results


def _first_value_s(cols):
    ok = np.isfinite(cols["ekf_roll_deg"])
    return round(float(cols["time_boot_s"][ok][0] - cols["time_boot_s"][0]), 2) if ok.any() else None


def sweep_scenario(rate: float, vibration: bool, turbulence: str = "moderate"):
    sc = load_scenario("rate_sweep")
    sim = dataclasses.replace(sc.sim, integration_hz=250.0 if rate == 250.0 else 200.0)
    tel = dataclasses.replace(sc.telemetry, imu_hz=rate, attitude_hz=min(rate, 10.0),
                              sample_jitter_s=min(sc.telemetry.sample_jitter_s, 0.2 / rate))
    vib = sc.sensors.vibration if vibration else dataclasses.replace(sc.sensors.vibration,
                                                                       low_active_below_rpm=0.0)
    atm = dataclasses.replace(sc.atmosphere, turbulence=turbulence)
    return dataclasses.replace(sc, sim=sim, telemetry=tel, atmosphere=atm,
                               sensors=dataclasses.replace(sc.sensors, vibration=vib))


def bench_sim(out_dir: Path, config, quick: bool, pool: dict, rates=None,
              turbulences=("moderate",)) -> dict:
    rates = rates or (QUICK_RATES if quick else RATES)
    duration = 120.0 if quick else 150.0
    loss = round(0.3 * duration, 1)
    results = {}
    cases = [(turb, vib) for turb in turbulences for vib in ((False,) if quick else (False, True))]
    for turbulence, vibration in cases:
        for rate in rates:
            label = (f"{rate:g}hz" + ("_lowrpm_vib" if vibration else "")
                     + ("" if turbulence == "moderate" else f"_{turbulence}"))
            res = simulate(sweep_scenario(rate, vibration, turbulence), duration_s=duration, seed=7,
                           out_path=out_dir / f"sim_{label}.tlog")
            entry = {}
            for pre in (False, True):
                cfg = dataclasses.replace(config, prefilter=dataclasses.replace(config.prefilter, enabled=pre))
                cols = drive(res.tlog_path, out_dir / f"sim_{label}_pre{int(pre)}", [f"ahrs:loss@{loss}"], cfg)
                window = "from loss+5s"
                scores = score_against_truth(out_dir / f"sim_{label}_pre{int(pre)}" / "estimates.csv",
                                             res.truth_path, cols["channels"], [(window, loss + 5.0, None)])
                part = {}
                for column in ("roll_deg", "pitch_deg", "heading_deg", "ekf_roll_deg", "ekf_pitch_deg",
                               "ekf_yaw_deg"):
                    s = (scores.get(column) or {}).get(window) or {}
                    part[column.replace("_deg", "_rms_deg")] = s.get("rms")
                part["virtual_roll_availability"] = ((scores.get("roll_deg") or {}).get(window) or {}).get(
                    "availability")
                part["ekf_first_value_s"] = _first_value_s(cols)
                part["ekf_counters"] = {k: v for k, v in cols["counters"].items()
                                        if k in ("resets", "long_step_reinit", "accel_updates",
                                                 "gravity_updates")}
                entry["prefilter_on" if pre else "prefilter_off"] = part
                if not pre:
                    from companion.sim import read_truth_csv, truth_at

                    truth = read_truth_csv(res.truth_path)
                    t = cols["time_boot_s"]
                    ref = {a: truth_at(truth, t, f"{a}_deg") for a in ("roll", "pitch", "yaw")}
                    trel = t - t[0]
                    sigma_errors(cols, trel > 10.0, ref, pool)
            results[label] = entry
    return results


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer rates, shorter flights")
    ap.add_argument("--out", default=None, help="keep logs and outputs here")
    ap.add_argument("--only", default="real,sim", help="comma list: real,sim")
    ap.add_argument("--config", default=None, help="a companion config file (TOML)")
    ap.add_argument("--real-dir", default=str(REAL_DIR), help="the real logs (shared/data/real)")
    ap.add_argument("--flights", default=None,
                    help="comma list of substrings: only the real flights whose name holds one")
    ap.add_argument("--rates", default=None, help="comma list of simulated IMU rates, Hz")
    ap.add_argument("--turbulence", default="moderate",
                    help="comma list of simulated turbulence levels (calm, light, moderate, severe)")
    ap.add_argument("--truncate", default=None,
                    help="comma list of real-log lengths, s ('full' = uncut): replay each real log cut "
                         "to that length too (real_cuts)")
    ap.add_argument("--truncate-from", default="start",
                    help="comma list: where the cuts are taken (start, mid)")
    ap.add_argument("--loss-at", default=None,
                    help="comma list of AHRS-loss times, percent of the (cut) flight (default 30)")
    args = ap.parse_args(argv)
    out_dir = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_rates_"))
    out_dir.mkdir(parents=True, exist_ok=True)
    config = load_config(args.config)
    report = {"benchmark": "rates", "quick": args.quick, "out": str(out_dir)}
    parts = args.only.split(",")
    cuts = args.truncate is not None or args.loss_at is not None
    if "real" in parts and cuts:
        from benchmarks import rates_cuts

        t0 = time.perf_counter()
        lengths = [None if v == "full" else float(v) for v in (args.truncate or "full").split(",")]
        losses = [float(v) for v in (args.loss_at or "30").split(",")]
        report["real_cuts"] = rates_cuts.bench_cuts(
            sys.modules[__name__], out_dir, config, lengths, args.truncate_from.split(","), losses,
            Path(args.real_dir), args.flights.split(",") if args.flights else None)
        report["real_cuts_wall_s"] = round(time.perf_counter() - t0, 1)
    elif "real" in parts:
        t0 = time.perf_counter()
        pool = defaultdict(list)
        report["real"] = bench_real(out_dir, config, pool, Path(args.real_dir),
                                    args.flights.split(",") if args.flights else None)
        if not report["real"]:
            raise SystemExit(f"no real logs found in {args.real_dir}")
        report["sigma_real_vs_recorded"] = sigma_table(pool)
        report["real_wall_s"] = round(time.perf_counter() - t0, 1)
    if "sim" in parts:
        t0 = time.perf_counter()
        pool = defaultdict(list)
        rates = tuple(float(r) for r in args.rates.split(",")) if args.rates else None
        report["sim"] = bench_sim(out_dir, config, args.quick, pool, rates,
                                  tuple(args.turbulence.split(",")))
        report["sigma_sim_vs_truth"] = sigma_table(pool)
        report["sim_wall_s"] = round(time.perf_counter() - t0, 1)
    if cuts:
        from benchmarks import rates_cuts

        print(rates_cuts.dumps(report))
    else:
        print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
