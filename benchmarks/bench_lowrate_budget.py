"""The EKF roll/pitch error budget at a 2.5 Hz IMU (issue 13): which term costs how much.

Prints one JSON document with four parts, all on real logs:

* ``reference``: the 2.5 Hz ATTITUDE reference of the 10 Hz log, linearly interpolated
  as ``estimates.csv``'s ``ref_*`` columns are, against a "truth" between its samples
  carried by the 10 Hz gyro from both neighbouring samples (weighted by distance).
  This is the scoring's own error (a): RMS overall and by distance from a sample.
* ``gyro_path`` / ``specific_force``: open loop, the 10 Hz log's IMU cut to 2.5 Hz
  snapshots (as ``bench_rates.decimate_tlog`` does). The error of the linearly
  interpolated rate's integral per interval against the 10 Hz one (b), with the
  process-noise model of ``DelayedAttitudeEstimator.step`` beside it. The same for
  the mean specific force over each GNSS fix interval (c), what the GNSS-gravity
  measurement needs.
* ``closed_loop``: the 10 Hz log replayed with ``ahrs:loss@30 %``, EKF roll/pitch RMS
  from the loss + 5 s. Variants: the log as it is; only the gyro reduced to 2.5 Hz
  information (the 10 Hz stream with the gyro interpolated between the kept
  samples); only the accelerometer so reduced; both; and the true 2.5 Hz stream.
* ``by_row``: per 2.5 Hz flight (the decimation and every ``alfa_2hz`` log), the EKF
  error on rows at an IMU sample and on rows 0.15-0.3 s and 0.3-1 s after one, where
  the output is carried (d), and the best shift of the reference in time.

Usage: ``python3 benchmarks/bench_lowrate_budget.py [--quick] [--real-dir DIR]``
(``--quick``: the 10 Hz log's parts only).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import bench_rates as br  # noqa: E402
from companion.ekf.rotations import euler_from_quat, quat_conj, quat_from_euler, quat_from_rotvec, quat_mul  # noqa: E402
from companion.samples import AttitudeSample, GpsSample, ImuSample  # noqa: E402

PERIOD = 0.4  # 2.5 Hz


def _rms(x, axis=0):
    x = np.asarray(x, float)
    return np.sqrt(np.mean(x * x, axis=axis)).round(3).tolist()


def _kept(times):
    """Indices a 2.5 Hz decimation keeps (``decimate_tlog``'s rule)."""
    keep = [0]
    for i in range(1, len(times)):
        if times[i] - times[keep[-1]] >= 0.9 * PERIOD:
            keep.append(i)
    return np.array(keep)


def _streams(samples):
    imu = [s for s in samples if isinstance(s, ImuSample) and s.instance == 0]
    att = [s for s in samples if isinstance(s, AttitudeSample) and s.source == "ATTITUDE"]
    gps = [s for s in samples if isinstance(s, GpsSample) and s.instance == 0]
    return (np.array([s.time_s for s in imu]), np.array([s.gyro_rad_s for s in imu]),
            np.array([s.specific_force_m_s2 for s in imu]), np.array([s.time_s for s in att]),
            np.array([(s.roll_rad, s.pitch_rad, s.yaw_rad) for s in att]), np.array([s.time_s for s in gps]))


def _carry(q, t0, t1, ti, g):
    """``q`` carried from t0 to t1 by the gyro (midpoint rate per IMU step)."""
    grid = np.concatenate([[t0], ti[(ti > t0) & (ti < t1)], [t1]])
    for a, b in zip(grid[:-1], grid[1:]):
        w = [np.interp(0.5 * (a + b), ti, g[:, k]) for k in range(3)]
        q = quat_mul(q, quat_from_rotvec(*(np.array(w) * (b - a))))
    return q


def reference_part(ti, g, ta, ea) -> dict:
    """(a): the linearly interpolated ATTITUDE against the two-sided gyro truth."""
    errs, dist = [], []
    for k in range(len(ta) - 1):
        t0, t1 = ta[k], ta[k + 1]
        if not 0.2 < t1 - t0 < 0.6:
            continue
        q0, q1 = quat_from_euler(*ea[k]), quat_from_euler(*ea[k + 1])
        for t in ti[(ti > t0 + 0.01) & (ti < t1 - 0.01)]:
            w = (t - t0) / (t1 - t0)
            fwd = np.degrees(euler_from_quat(_carry(q0, t0, t, ti, g)))
            back = np.degrees(euler_from_quat(quat_mul(q1, quat_conj(_carry((1.0, 0.0, 0.0, 0.0), t, t1, ti, g)))))
            truth = fwd + w * br._wrap_deg(back - fwd)
            lin = np.degrees(ea[k]) + w * br._wrap_deg(np.degrees(ea[k + 1] - ea[k]))
            errs.append(br._wrap_deg(lin - truth)[:2])
            dist.append(min(w, 1.0 - w) * (t1 - t0))
    errs, dist = np.array(errs), np.array(dist)
    out = {"rows": len(errs), "roll_pitch_rms_deg": _rms(errs)}
    for lo, hi in ((0.0, 0.07), (0.07, 0.14), (0.14, 0.3)):
        s = (dist >= lo) & (dist < hi)
        out[f"from_sample_{lo:g}_{hi:g}_s"] = _rms(errs[s]) if s.any() else None
    return out


def open_loop_parts(ti, g, f, tg) -> tuple:
    """(b) and (c): 2.5 Hz snapshots against the 10 Hz stream."""
    keep = _kept(ti)
    cum = lambda t, x: np.concatenate([[np.zeros(3)], np.cumsum(0.5 * (x[1:] + x[:-1]) * np.diff(t)[:, None], 0)])  # noqa: E731
    cg = cum(ti, g)
    e, iso, axis = [], [], []
    for a, b in zip(keep[:-1], keep[1:]):
        dt = ti[b] - ti[a]
        if dt > 1.5 * PERIOD:
            continue
        e.append(0.5 * (g[a] + g[b]) * dt - (cg[b] - cg[a]))
        iso.append(np.linalg.norm(g[b] - g[a]) * dt / np.sqrt(12.0))
        axis.append(np.abs(g[b] - g[a]) * dt / np.sqrt(12.0))
    gyro = {"intervals": len(e), "linear_error_rms_deg_xyz": _rms(np.degrees(e)),
            "model_isotropic_rms_deg_each_axis": round(float(np.degrees(np.sqrt(np.mean(np.square(iso))))), 3),
            "model_per_axis_rms_deg_xyz": _rms(np.degrees(axis))}
    tk, fk = ti[keep], f[keep]
    c10, c25 = cum(ti, f), cum(tk, fk)
    at = lambda t, c, x: np.array([np.interp(x, t, c[:, k]) for k in range(3)])  # noqa: E731
    err = []
    for t1, t2 in zip(tg[:-1], tg[1:]):
        dt = t2 - t1
        if 0.1 <= dt <= 1.5 and tk[0] <= t1 and t2 <= tk[-1]:
            err.append(((at(tk, c25, t2) - at(tk, c25, t1)) - (at(ti, c10, t2) - at(ti, c10, t1))) / dt)
    force = {"intervals": len(err), "mean_force_error_rms_m_s2_xyz": _rms(err),
             "ekf_r_accel_m_s2": br.load_config().ekf.att_gnss_gravity_r_accel_m_s2}
    return gyro, force


def _variant(samples, name):
    """The 10 Hz log with the gyro and/or accelerometer reduced to 2.5 Hz information."""
    if name == "as_is":
        return samples
    per = {}
    for i, s in enumerate(samples):
        if isinstance(s, ImuSample):
            per.setdefault(s.instance, []).append(i)
    kept, series = set(), {}
    for inst, idx in per.items():
        k = [idx[j] for j in _kept(np.array([samples[i].time_s for i in idx]))]
        kept.update(k)
        series[inst] = (np.array([samples[i].time_s for i in k]), np.array([samples[i].gyro_rad_s for i in k]),
                        np.array([samples[i].specific_force_m_s2 for i in k]))
    out = []
    for i, s in enumerate(samples):
        if not isinstance(s, ImuSample):
            out.append(s)
        elif name == "imu_2_5hz":
            if i in kept:
                out.append(s)
        else:
            t, g, f = series[s.instance]
            lerp = lambda a: tuple(float(np.interp(s.time_s, t, a[:, k])) for k in range(3))  # noqa: E731
            out.append(dataclasses.replace(
                s, gyro_rad_s=lerp(g) if name in ("gyro_2_5hz", "both_2_5hz") else s.gyro_rad_s,
                specific_force_m_s2=lerp(f) if name in ("accel_2_5hz", "both_2_5hz") else s.specific_force_m_s2))
    return out


def _loss(path, samples=None):
    times = [s.time_s for s in (samples or br._samples(path)) if isinstance(s, ImuSample)]
    return round(0.3 * (max(times) - min(times)), 1)


def closed_loop_part(path, samples, out_dir) -> dict:
    loss = _loss(path, samples)
    out = {"ahrs_loss_at_s": loss}
    for name in ("as_is", "gyro_2_5hz", "accel_2_5hz", "both_2_5hz", "imu_2_5hz"):
        cols = br.drive(path, out_dir / name, [f"ahrs:loss@{loss}"], samples=_variant(samples, name))
        m = cols["time_boot_s"] - cols["time_boot_s"][0] >= loss + 5.0
        out[name] = {a: br._rms(br._wrap_deg(cols[f"ekf_{a}_deg"] - cols[f"ref_{a}_deg"])[m]) for a in ("roll", "pitch")}
    return out


def by_row(path, out_dir) -> dict:
    """(d): EKF error by the row's age since the last IMU sample, and the best time shift."""
    samples = list(br._samples(path))
    ti, _, _, ta, ea, _ = _streams(samples)
    loss = _loss(path, samples)
    c = br.drive(path, out_dir, [f"ahrs:loss@{loss}"], samples=samples)
    t = c["time_boot_s"]
    m = (t - t[0] >= loss + 5.0) & np.isfinite(c["ekf_roll_deg"]) & np.isfinite(c["ref_roll_deg"])
    k = np.clip(np.searchsorted(ti, t[m] + 1e-6) - 1, 0, len(ti) - 1)
    age = t[m] - ti[k]
    out = {}
    for ax, i in (("roll", 0), ("pitch", 1)):
        e = br._wrap_deg(c[f"ekf_{ax}_deg"] - c[f"ref_{ax}_deg"])[m]
        part = {"all": br._rms(e)}
        for lo, hi in ((-1e-3, 0.005), (0.15, 0.3), (0.3, 1.0)):
            s = (age > lo) & (age <= hi)
            part[f"age_{max(lo, 0):g}_{hi:g}_s"] = [int(s.sum()), br._rms(e[s]) if s.any() else None]
        ang = np.degrees(np.unwrap(ea[:, i]))
        shifts = [(round(float(s), 2), br._rms(br._wrap_deg(c[f"ekf_{ax}_deg"][m] - np.interp(t[m] + s, ta, ang))))
                  for s in np.arange(-0.2, 0.201, 0.02)]
        part["best_reference_shift_s"] = min(shifts, key=lambda x: x[1])
        out[ax] = part
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the 10 Hz log's parts only")
    ap.add_argument("--real-dir", default=str(br.REAL_DIR))
    args = ap.parse_args(argv)
    real = Path(args.real_dir)
    out_dir = Path(tempfile.mkdtemp(prefix="bench_lowrate_budget_"))
    log10 = real / br.ALFA_10HZ.name
    samples = list(br._samples(log10))
    ti, g, f, ta, ea, tg = _streams(samples)
    gyro, force = open_loop_parts(ti, g, f, tg)
    report = {"benchmark": "lowrate_budget", "log_10hz": log10.name,
              "reference": reference_part(ti, g, ta, ea), "gyro_path": gyro, "specific_force": force,
              "closed_loop": closed_loop_part(log10, samples, out_dir / "closed")}
    if not args.quick:
        flights = [br.decimate_tlog(log10, out_dir / "alfa_10hz_to_2.5hz.tlog", 2.5)]
        flights += sorted((real / br.ALFA_2HZ.name).glob("*.tlog"))
        report["by_row"] = {p.stem: by_row(p, out_dir / f"rows_{p.stem}") for p in flights}
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
