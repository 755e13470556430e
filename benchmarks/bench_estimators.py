"""Accuracy, availability and cost of the analytical-redundancy estimators.

Prints one JSON object:
* ``simulated``: per scenario (10 Hz ArduPlane-like and >= 50 Hz PX4-like IMU, via
  ``companion.sim.simulate``), with all sensors and with ``ahrs:loss`` mid-flight:
  RMS error vs the simulator's truth, availability, and the ratio to Kosacki & Tomczyk
  Table 1 (< 1 = better than the paper);
* ``synthetic``: the same on the kinematic circuit of ``companion.estimators.synthetic``
  (exact truth, white noise), 10 Hz and 50 Hz;
* ``real``: the ArduPlane log vs its recorded ATTITUDE (from replay's summary);
* ``cost``: frontend time per epoch, and replay of the real log / bare pymavlink read
  of the same file (measured in this run);
* ``voting``: per log (every real log at hand: the 10 Hz log and alfa_2hz/*, and
  simulated flights at 2.5/10/50 Hz IMU) with ``ahrs:loss`` at 30 % of the flight,
  scored from the loss + 5 s: virtual RMS, the best single provider on the same rows
  and their ratio (target <= 1.1), sources; and the σ calibration per provider
  (share of |err| within 1σ / 2σ, ≈ 0.68 / 0.95 when honest) over the flight.

Usage: python3 benchmarks/bench_estimators.py [--duration 300] [--quick] [--voting-only]
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.estimators.synthetic import Noise, circuit, kinematic_flight, run_pipeline  # noqa: E402

from benchmarks.real_data import alfa_tlog  # noqa: E402

REAL = alfa_tlog()
TABLE1 = {"roll_yaw_rate": 2.1, "roll_track_rate": 1.2, "roll_mag_heading_rate": 3.3,
          "pitch_accel": 1.6, "pitch_fpa_aoa": 2.7, "heading_gps_wind": 10.8, "track_wind": 13.4}
SCORED = {"roll_yaw_rate": "roll", "roll_track_rate": "roll", "roll_mag_heading_rate": "roll",
          "roll_gravity": "roll", "pitch_accel": "pitch", "pitch_fpa_aoa": "pitch",
          "pitch_gravity": "pitch", "heading_gps_wind": "yaw", "heading_mag": "yaw",
          "heading_gps_course": "yaw", "track_wind": "track", "roll": "roll", "pitch": "pitch",
          "heading": "yaw"}


def _score(t_est, v_est_deg, t_truth, truth_deg, wrap):
    ok = ~np.isnan(v_est_deg)
    if not ok.any():
        return None
    ref = np.interp(t_est[ok], t_truth, np.unwrap(np.radians(truth_deg)) if wrap else truth_deg)
    ref = np.degrees(ref) if wrap else ref
    err = v_est_deg[ok] - ref
    err = (err + 180.0) % 360.0 - 180.0
    return round(float(np.sqrt(np.mean(err ** 2))), 3)


def _entry(rms, avail, name):
    out = {"rms_deg": rms, "availability": round(avail, 3)}
    if name in TABLE1 and rms is not None:
        out["table1_deg"] = TABLE1[name]
        out["ratio_to_table1"] = round(rms / TABLE1[name], 3)
    return out


def score_sim(out_dir: Path, truth_csv: Path, t_from: float):
    truth = list(csv.DictReader(open(truth_csv)))
    tt = np.array([float(r["time_boot_s"]) for r in truth])
    tr = {k: np.array([float(r[k]) for r in truth]) for k in ("roll_deg", "pitch_deg", "yaw_deg", "track_deg")}
    rows = list(csv.DictReader(open(out_dir / "estimates.csv")))
    t = np.array([float(r["time_boot_s"]) for r in rows])
    sel = t >= t_from
    res = {}
    for name, axis in SCORED.items():
        col = f"{name}_deg"
        if col not in rows[0]:
            continue
        v = np.array([float(r[col]) if r[col] != "" else np.nan for r in rows])
        res[name] = _entry(_score(t[sel], v[sel], tt, tr[f"{axis}_deg"], axis in ("yaw", "track")),
                           float(np.mean(~np.isnan(v[sel]))), name)
    return res


def simulated(duration, quick):
    from companion.replay import replay_log
    from companion.sim import simulate

    out = {}
    scenarios = [("pattern", "10 Hz IMU (ArduPlane-like)"), ("px4_highrate", ">= 100 Hz IMU (PX4-like)")]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name, what in scenarios[: 1 if quick else 2]:
            r = simulate(name, duration_s=duration, seed=7, out_path=tmp / name / "f.tlog")
            truth = list(csv.DictReader(open(r.truth_path)))
            t0 = float(truth[0]["time_boot_s"])
            t_loss = duration / 2
            entry = {"what": what, "duration_s": duration}
            for label, inj in (("all_sensors", ()), (f"ahrs_loss_at_{t_loss:.0f}s", (f"ahrs:loss@{t_loss}",))):
                od = tmp / name / label
                replay_log(r.tlog_path, od, injections=inj)
                # score after 60 s (learning) or after the loss
                entry[label] = score_sim(od, r.truth_path, t0 + (60.0 if not inj else t_loss + 1.0))
            out[name] = entry
    return out


def synthetic():
    noise = Noise(accel_m_s2=0.05, gyro_rad_s=0.002, gps_vel_m_s=0.1, tas_m_s=0.1, baro_m=0.1,
                  mag_gauss=0.002, quantise=True)
    out = {}
    for rate in (10.0, 50.0):
        fl = kinematic_flight(circuit() * 2, imu_rate_hz=rate, wind_ne=(3.0, -4.0), noise=noise, seed=5)
        for label, drop in (("all_sensors", ()), ("ahrs_loss_at_120s", (("ahrs", 130.0),))):
            _, snaps = run_pipeline(fl.samples, drop=drop)
            t_from = 40.0 if not drop else 131.0
            snaps = [s for s in snaps if s.time_s >= t_from]
            t = np.array([s.time_s for s in snaps])
            res = {}
            for name, axis in SCORED.items():
                v = np.array([s.values.get(name) if s.values.get(name) is not None else np.nan
                              for s in snaps], dtype=float)
                truth = fl.truth[axis if axis != "yaw" else "yaw"]
                res[name] = _entry(_score(t, np.degrees(v), fl.truth["t"], np.degrees(truth),
                                          axis in ("yaw", "track")),
                                   float(np.mean(~np.isnan(v))), name)
            out[f"{rate:.0f}hz_{label}"] = res
    return out


def real():
    from companion.replay import replay_log

    if not REAL.exists():
        return {"skipped": f"absent: {REAL}"}
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, inj in (("all_sensors", ()), ("ahrs_loss_at_60s", ("ahrs:loss@60",))):
            s = replay_log(REAL, Path(tmp) / label, injections=inj)
            out[label] = {k[:-4] if k.endswith("_deg") else k: v for k, v in s["estimators"].items()
                          if not k.startswith("ekf")}
    return out


def cost():
    from companion.replay import replay_log
    from pymavlink import mavutil

    res = {}
    fl = kinematic_flight(circuit(), imu_rate_hz=50.0, wind_ne=(3.0, -4.0), seed=1)
    t = time.perf_counter()
    core, snaps = run_pipeline(fl.samples)
    dt = time.perf_counter() - t
    res["frontend_only_us_per_epoch_incl_observe"] = round(1e6 * dt / len(snaps), 1)
    if REAL.exists():
        t = time.perf_counter()
        m = mavutil.mavlink_connection(str(REAL))
        n = 0
        while m.recv_match() is not None:
            n += 1
        bare = time.perf_counter() - t
        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            replay_log(REAL, Path(tmp))
            full = time.perf_counter() - t
        res.update(pymavlink_bare_read_s=round(bare, 3), full_replay_s=round(full, 3),
                   parse_over_replay_ratio=round(bare / full, 3), messages=n)
    return res


def _vote_case(log, use_truth):
    """Virtual vs best single provider after ahrs:loss@30 %, and σ calibration."""
    from companion.estimators.calibration import (angle_error_deg, calibrate_traces, column,
                                                  provider_traces, reference_deg)
    from mavlink_bridge.logs import open_log

    src = open_log(log)
    times = [t for _, t in src]
    src.close()
    t_loss = 0.3 * (times[-1] - times[0])
    tr = provider_traces(log, [f"ahrs:loss@{t_loss:.1f}"])
    t = np.asarray(tr.t)
    sel = t >= t[0] + t_loss + 5.0
    res = {"ahrs_loss_at_s": round(t_loss, 1)}
    for q in ("roll", "pitch", "heading"):
        ref = reference_deg(tr, q, use_truth)[sel]
        virt = angle_error_deg(column(tr.output[q], 0)[sel], ref)
        best = None
        for name, col in tr.providers.get(q, {}).items():
            e = angle_error_deg(column(col, 0)[sel], ref)
            ok = np.isfinite(e) & np.isfinite(virt)
            if name == "ahrs" or not ok.any() or ok.sum() < 0.9 * np.isfinite(virt).sum():
                continue  # the best *single* provider must cover the rows
            rp, rv = (float(np.sqrt(np.mean(x[ok] ** 2))) for x in (e, virt))
            if best is None or rp < best[1]:
                best = (name, rp, rv)
        srcs = {}
        for o in np.array(tr.output[q], dtype=object)[sel]:
            if o is not None:
                srcs[o[2]] = srcs.get(o[2], 0) + 1
        okv = np.isfinite(virt)
        res[q] = {"virtual_rms_deg": round(float(np.sqrt(np.mean(virt[okv] ** 2))), 2) if okv.any() else None,
                  "availability": round(float(okv.mean()), 3),
                  "best_provider": best[0] if best else None,
                  "best_rms_deg_same_rows": round(best[1], 2) if best else None,
                  "ratio_virtual_to_best": round(best[2] / best[1], 2) if best else None,
                  "sources": srcs}
    cal = calibrate_traces(tr, t[0] + 20.0, use_truth)
    keys = ("within_1sigma", "within_2sigma", "model_within_1sigma", "model_within_2sigma", "n")
    res["sigma_calibration"] = {q: {n: {k: c[k] for k in keys if k in c}
                                    for n, c in per.items()} for q, per in cal.items()}
    return res


def voting(duration, quick):
    import dataclasses

    from companion.sim import simulate
    from companion.sim.scenario import load_scenario

    out = {}
    logs = [] if not REAL.exists() else [REAL] + sorted((REAL.parent / "alfa_2hz").glob("*.tlog"))
    for log in logs[: 2 if quick else None]:
        out[log.stem] = _vote_case(log, use_truth=False)
    with tempfile.TemporaryDirectory() as tmp:
        for rate in ((10.0,) if quick else (2.5, 10.0, 50.0)):
            sc = load_scenario("pattern")
            # 2.5 Hz: the ATTITUDE at the IMU rate too (a GCS tlog at default rates)
            tel = dataclasses.replace(sc.telemetry, imu_hz=rate,
                                      attitude_hz=min(sc.telemetry.attitude_hz, rate))
            r = simulate(dataclasses.replace(sc, telemetry=tel), duration_s=duration, seed=7,
                         out_path=Path(tmp) / f"p{rate:g}.tlog")
            out[f"sim_pattern_{rate:g}hz"] = _vote_case(r.tlog_path, use_truth=True)
    rat = {q: [v[q]["ratio_virtual_to_best"] for v in out.values()
               if isinstance(v, dict) and v.get(q, {}).get("ratio_virtual_to_best") is not None]
           for q in ("roll", "pitch", "heading")}
    out["summary"] = {q: {"median_ratio": round(float(np.median(r)), 2), "max_ratio": max(r),
                          "cases_over_1.1": sum(1 for x in r if x > 1.1), "cases": len(r)}
                      for q, r in rat.items() if r}
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--voting-only", action="store_true")
    args = ap.parse_args()
    if args.voting_only:
        print(json.dumps({"voting": voting(min(args.duration, 180.0), args.quick)}, indent=1))
        return
    out = {"voting": voting(min(args.duration, 180.0), args.quick), "synthetic": synthetic(), "real": real(), "cost": cost()}
    try:
        out["simulated"] = simulated(args.duration, args.quick)
    except ImportError as exc:
        out["simulated"] = {"skipped": str(exc)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
