"""Benchmark of the independent AHRS (dual-structure EKF, companion.ekf).

Prints one JSON document:

* ``attitude``: roll/pitch/heading RMS against simulated truth (companion.sim,
  JSBSim) for the default "pattern" flight (10 Hz ArduPlane IMU, GNSS) and the
  "px4_highrate" flight (250 Hz), through the full replay pipeline.
* ``vibration``: the "rpm_reduction" flight with a 100 Hz IMU and strong engine
  vibration (incl. the 0.5-3.5 Hz structural vibration at low RPM): the same EKF
  fed by the adaptive pre-filter (companion.prefilter) vs by a constant 10 Hz
  linear-phase low-pass (thesis ch. 8), each with its exact delay.
* ``vibration_synthetic``: the same comparison on synthetic truth with a 1.5 Hz /
  3 Hz structural vibration small enough to pass the dynamics detector.
* ``outages``: 30 s outages every 5 min (thesis §4.3), position and velocity
  drift at the end of each outage, A.2 tuning and a lower velocity noise.
* ``cost``: EKF per IMU step at 100 Hz, as fraction of real time, and relative
  to pymavlink's per-message parse cost measured in the same run.

Usage: ``python3 benchmarks/bench_ekf.py [--quick] [--out DIR] [--only PART,...]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.config import load_config  # noqa: E402
from companion.core import FilteredImu, SensorCache  # noqa: E402
from companion.ekf import EkfComponent, EkfConfig  # noqa: E402
from companion.samples import GpsSample, ImuSample  # noqa: E402
from companion.sim import load_scenario, read_truth_csv, simulate  # noqa: E402


def _wrap_deg(x):
    return (x + 180.0) % 360.0 - 180.0


def _rms(x):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return round(float(np.sqrt(np.mean(x ** 2))), 3) if x.size else None


def _decode(tlog: Path):
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log

    dec = Decoder()
    samples = []
    source = open_log(tlog)
    for msg, log_time in source:
        samples.extend(dec.decode(msg, log_time))
    source.close()
    samples = [s for s in samples if math.isfinite(s.time_s)]
    samples.sort(key=lambda s: s.time_s)
    return samples


def _truth(truth_path: Path):
    tr = read_truth_csv(truth_path)
    t = tr["time_boot_s"]
    return {"t": t, "roll": tr["roll_deg"], "pitch": tr["pitch_deg"],
            "yaw": np.degrees(np.unwrap(np.radians(tr["yaw_deg"]))), "phase": tr["phase"],
            "lat": np.radians(tr["lat_deg"]), "lon": np.radians(tr["lon_deg"]), "alt": tr["alt_msl_m"],
            "vn": tr["vn_m_s"], "ve": tr["ve_m_s"], "vd": tr["vd_m_s"]}


def _score(times, est, truth, skip_s=30.0, mask=None):
    t = np.asarray(times)
    m = t > t[0] + skip_s if mask is None else mask
    out = {}
    for axis in ("roll", "pitch", "yaw"):
        ref = np.interp(t, truth["t"], truth[axis])
        err = _wrap_deg(np.asarray(est[axis]) - ref)
        out[f"{axis}_rms_deg"] = _rms(err[m])
        finite = err[m][np.isfinite(err[m])]
        out[f"{axis}_max_deg"] = round(float(np.max(np.abs(finite))), 2) if finite.size else None
    return out


def _run(samples, config: EkfConfig, prefilter=None, drop=None):
    """EKF over decoded samples; state recorded at each primary IMU sample."""
    comp = EkfComponent(config)
    cache = SensorCache()
    rec = {"t": [], "roll": [], "pitch": [], "yaw": [], "aiding": [], "pos": [], "vel": []}
    cost = 0.0
    n_imu = 0
    for s in samples:
        if drop is not None and drop(s):
            continue
        if prefilter is not None:
            prefilter(s, cache)
        t0 = time.perf_counter()
        comp.observe(s, cache)
        cost += time.perf_counter() - t0
        cache.store(s)
        if isinstance(s, ImuSample) and s.instance == cache.primary_imu_instance:
            n_imu += 1
            a = comp.attitude.attitude() if comp.attitude.initialized else None
            rec["t"].append(s.time_s)
            if a is None:
                a = (math.nan,) * 3
            rec["roll"].append(math.degrees(a[0]))
            rec["pitch"].append(math.degrees(a[1]))
            rec["yaw"].append(math.degrees(a[2]) if comp.attitude.ekf.heading_initialized else math.nan)
            rec["aiding"].append(1.0 if comp.attitude.accel_aiding else 0.0)
            pos = comp.position
            rec["pos"].append(pos.position if pos.initialized else (math.nan,) * 3)
            rec["vel"].append(pos.velocity_ned() if pos.initialized else (math.nan,) * 3)
    rec = {k: np.asarray(v, float) for k, v in rec.items()}
    # yaw: unwrap relative to truth is done in _score via wrapping
    return rec, comp, cost, n_imu


def _sim(name, out_dir, duration=None, seed=1, modify=None):
    sc = load_scenario(name)
    if modify is not None:
        sc = modify(sc)
    return simulate(sc, duration_s=duration, seed=seed, out_path=Path(out_dir) / f"{name}.tlog")


def bench_attitude(out_dir, quick):
    """Full replay pipeline (prefilter -> ekf -> estimators), scored against truth."""
    from companion.replay import replay_log
    import csv

    results = {}
    for name, dur in (("pattern", 300.0 if quick else None), ("px4_highrate", 120.0 if quick else None)):
        res = _sim(name, out_dir, dur)
        replay_dir = Path(out_dir) / f"replay_{name}"
        summary = replay_log(res.tlog_path, replay_dir)
        with open(replay_dir / "estimates.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        col = lambda k: np.array([float(r[k]) if r[k] else math.nan for r in rows])  # noqa: E731
        t = col("time_boot_s")
        est = {"roll": col("ekf_roll_deg"), "pitch": col("ekf_pitch_deg"), "yaw": col("ekf_yaw_deg")}
        truth = _truth(res.truth_path)
        score = _score(t, est, truth)
        score["accel_aiding_fraction"] = round(float(np.nanmean(col("ekf_accel_aiding"))), 3)
        score["availability"] = round(float(np.isfinite(est["roll"]).mean()), 3)
        score["flight_s"] = summary["flight_duration_s"]
        score["imu_hz"] = res.scenario.telemetry.imu_hz
        score["replay_realtime_factor"] = summary["realtime_factor"]
        results[name] = score
    return results


class ConstantLowPass:
    """Causal linear-phase FIR low-pass (scipy.signal.firwin), exact delay."""

    def __init__(self, cutoff_hz, fs, numtaps=None):
        from scipy.signal import firwin

        numtaps = numtaps or int(round(fs / cutoff_hz * 4)) | 1
        self.taps = firwin(numtaps, cutoff_hz, fs=fs)
        self.delay_s = (numtaps - 1) / 2 / fs
        self.buf = np.zeros((numtaps, 3))
        self.n = 0

    def __call__(self, sample, cache):
        if not isinstance(sample, ImuSample):
            return
        self.buf = np.roll(self.buf, 1, axis=0)
        self.buf[0] = sample.specific_force_m_s2
        self.n += 1
        if self.n < len(self.taps):
            cache.filtered_imu = None
            return
        f = self.taps @ self.buf
        cache.filtered_imu = FilteredImu(sample.time_s, tuple(f.tolist()), sample.gyro_rad_s,
                                         self.delay_s, 0.0, None)


def bench_vibration(out_dir, quick):
    from companion.prefilter.component import PrefilterComponent
    from companion.prefilter.config import PrefilterConfig

    def strong(sc):
        vib = dataclasses.replace(sc.sensors.vibration, amp_x_m_s2=(1.0, 2.0), amp_y_m_s2=(0.6, 1.0),
                                  amp_z_m_s2=(2.0, 4.0), low_amp_m_s2=3.0)
        sensors = dataclasses.replace(sc.sensors, vibration=vib)
        tel = dataclasses.replace(sc.telemetry, imu_hz=100.0, attitude_hz=10.0)
        return dataclasses.replace(sc, sensors=sensors, telemetry=tel)

    res = _sim("rpm_reduction", out_dir, 120.0 if quick else None, modify=strong)
    samples = _decode(res.tlog_path)
    truth = _truth(res.truth_path)
    cfg = load_config().ekf
    pre = PrefilterComponent(PrefilterConfig())
    adaptive, comp_a, _, _ = _run(samples, cfg, prefilter=pre.observe)
    const = ConstantLowPass(10.0, 100.0)
    constant, comp_c, _, _ = _run(samples, cfg, prefilter=const)
    raw, _, _, _ = _run(samples, cfg)
    t = adaptive["t"]
    low = np.isin(np.asarray(truth["phase"], dtype=object)[np.clip(np.searchsorted(truth["t"], t), 0, len(truth["t"]) - 1)],
                  ["rpm_reduction"])
    out = {"flight_s": round(float(t[-1] - t[0]), 1), "imu_hz": 100.0,
           "constant_lowpass_delay_s": round(const.delay_s, 3)}
    for label, rec in (("adaptive_prefilter", adaptive), ("constant_10hz_lowpass", constant),
                       ("raw_accel", raw)):
        s = _score(rec["t"], rec, truth)
        s_low = _score(rec["t"], rec, truth, mask=low & (rec["t"] > rec["t"][0] + 30))
        out[label] = {"roll_rms_deg": s["roll_rms_deg"], "pitch_rms_deg": s["pitch_rms_deg"],
                      "yaw_rms_deg": s["yaw_rms_deg"],
                      "rpm_reduction_roll_rms_deg": s_low["roll_rms_deg"],
                      "rpm_reduction_pitch_rms_deg": s_low["pitch_rms_deg"],
                      "accel_aiding_fraction": round(float(rec["aiding"].mean()), 3)}
    return out


def bench_vibration_synthetic(out_dir, quick):
    """Synthetic truth (companion.ekf.synthetic), 100 Hz IMU: engine vibration at
    35 Hz (2 m/s² on z) plus a 1.5 Hz structural vibration of 0.9 m/s² — small enough
    to pass the dynamics detector's 0.1 g norm test, so it reaches the attitude unless
    the pre-filter removes it (the thesis ch. 8 situation)."""
    from companion.ekf.synthetic import (Segment, SensorErrors, Vibration, angle_error,
                                         simulate_flight)
    from companion.prefilter.component import PrefilterComponent
    from companion.prefilter.config import PrefilterConfig

    segs = [Segment(20, 0, 0, 0), Segment(60, 0, 0, 25), Segment(30, 8, 0, 25),
            Segment(60, 0, 2, 25), Segment(30, -8, 0, 25), Segment(60, 0, 0, 25)]
    if quick:
        segs = segs[:3]
    out = {"imu_hz": 100.0, "vibration": "35 Hz (1.0, 0.6, 2.0) m/s² + 1.5 Hz (0.45, 0.27, 0.9) m/s²"}
    for low_hz in (1.5, 3.0):
        err = SensorErrors(gyro_bias_rad_s=(0.005, -0.004, 0.002),
                           vibration=(Vibration(low_hz, (0.45, 0.27, 0.9)),
                                      Vibration(35.0, (1.0, 0.6, 2.0))))
        flight = simulate_flight(segs, imu_rate_hz=100.0, errors=err, seed=3)
        res = {}
        variants = (("adaptive_prefilter", False), ("constant_10hz_lowpass", False),
                    ("adaptive_prefilter_compensated", True), ("constant_10hz_lowpass_compensated", True))
        for label, compensate in variants:
            pre = (PrefilterComponent(PrefilterConfig()).observe if label.startswith("adaptive")
                   else ConstantLowPass(10.0, 100.0))
            cfg = dataclasses.replace(load_config().ekf, compensate_filtered_accel=compensate)
            rec, _, _, _ = _run(flight.samples, cfg, prefilter=pre)
            m = rec["t"] > 30.0
            er = np.degrees(angle_error(np.radians(rec["roll"][m]), flight.truth_at("roll", rec["t"][m])))
            ep = np.degrees(angle_error(np.radians(rec["pitch"][m]), flight.truth_at("pitch", rec["t"][m])))
            res[label] = {"roll_rms_deg": _rms(er), "pitch_rms_deg": _rms(ep),
                          "accel_aiding_fraction": round(float(rec["aiding"][m].mean()), 3)}
        out[f"low_{low_hz}hz"] = res
    return out


def bench_outages(out_dir, quick):
    dur = 660.0 if quick else 960.0
    res = _sim("pattern", out_dir, dur, seed=2)
    samples = _decode(res.tlog_path)
    truth = _truth(res.truth_path)
    t0 = min(s.time_s for s in samples)
    windows = [(t0 + 300.0 * k, t0 + 300.0 * k + 30.0) for k in range(1, int(dur // 300) + 1)
               if 300.0 * k + 30.0 <= dur]

    def drop(s):
        return isinstance(s, GpsSample) and any(a <= s.time_s < b for a, b in windows)

    out = {"outages": [[round(a - t0), round(b - t0)] for a, b in windows]}
    base = load_config().ekf
    lag = res.scenario.sensors.gps.latency_s  # the simulated receiver's latency
    out["gnss_latency_s"] = lag
    for label, cfg in (("A2_tuning", base),
                       ("A2_tuning_gnss_delay", dataclasses.replace(base, gnss_delay_s=lag)),
                       ("pos_q_vel_0.5_gnss_delay",
                        dataclasses.replace(base, pos_q_vel_m_s=0.5, gnss_delay_s=lag))):
        rec, comp, _, _ = _run(samples, cfg, drop=drop)
        ltp = comp._ltp
        tn = np.array([ltp.to_ned(la, lo, al) for la, lo, al in zip(truth["lat"], truth["lon"], truth["alt"])])
        t = rec["t"]
        truth_p = np.stack([np.interp(t, truth["t"], tn[:, k]) for k in range(3)], 1)
        truth_v = np.stack([np.interp(t, truth["t"], truth[k]) for k in ("vn", "ve", "vd")], 1)
        pe = rec["pos"] - truth_p
        ve = rec["vel"] - truth_v
        ends = []
        for a, b in windows:
            i = np.searchsorted(t, b) - 1
            ends.append({"horizontal_m": round(float(np.hypot(pe[i, 0], pe[i, 1])), 1),
                         "vertical_m": round(float(abs(pe[i, 2])), 1),
                         "velocity_m_s": round(float(np.linalg.norm(ve[i])), 2)})
        inside = np.zeros(t.size, bool)
        for a, b in windows:
            inside |= (t >= a) & (t < b)
        aided = (~inside) & (t > t0 + 60)
        out[label] = {"end_of_outage": ends,
                      "rms_in_outages_pos_m": _rms(np.linalg.norm(pe[inside], axis=1)),
                      "rms_in_outages_vel_m_s": _rms(np.linalg.norm(ve[inside], axis=1)),
                      "rms_gnss_aided_pos_m": _rms(np.linalg.norm(pe[aided], axis=1)),
                      "rms_gnss_aided_vel_m_s": _rms(np.linalg.norm(ve[aided], axis=1)),
                      "attitude_during_outages": _score(t, rec, truth, mask=inside)}
    return out


def bench_cost(out_dir, quick):
    def hundred(sc):
        return dataclasses.replace(sc, telemetry=dataclasses.replace(sc.telemetry, imu_hz=100.0))

    res = _sim("pattern", out_dir, 120.0 if quick else 300.0, modify=hundred, seed=3)
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(res.tlog_path))
    n_msg = 0
    t0 = time.perf_counter()
    while conn.recv_msg() is not None:
        n_msg += 1
    parse_s = time.perf_counter() - t0
    samples = _decode(res.tlog_path)
    best = None
    for _ in range(3):
        _, comp, cost, n_imu = _run(samples, load_config().ekf)
        best = cost if best is None else min(best, cost)
    per_step = best / n_imu
    per_msg = parse_s / n_msg
    return {"imu_hz": 100.0, "imu_steps": n_imu,
            "ekf_us_per_imu_step": round(per_step * 1e6, 1),
            "ekf_fraction_of_real_time_at_100hz": round(per_step * 100.0, 5),
            "pymavlink_us_per_message": round(per_msg * 1e6, 1),
            "pymavlink_messages_per_imu_step": round(n_msg / n_imu, 2),
            "ekf_step_over_pymavlink_parse_per_imu_step": round(per_step / (per_msg * n_msg / n_imu), 3),
            "ekf_step_over_one_pymavlink_message": round(per_step / per_msg, 3)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter flights")
    ap.add_argument("--out", default=None, help="keep the simulated logs here")
    ap.add_argument("--only", default=None, help="comma list: attitude,vibration,vibration_synthetic,outages,cost")
    args = ap.parse_args(argv)
    out_dir = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_ekf_"))
    out_dir.mkdir(parents=True, exist_ok=True)
    parts = {"attitude": bench_attitude, "vibration": bench_vibration,
             "vibration_synthetic": bench_vibration_synthetic,
             "outages": bench_outages, "cost": bench_cost}
    chosen = args.only.split(",") if args.only else list(parts)
    report = {"benchmark": "ekf", "quick": args.quick}
    for name in chosen:
        t0 = time.perf_counter()
        report[name] = parts[name](out_dir, args.quick)
        report[name]["bench_wall_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
