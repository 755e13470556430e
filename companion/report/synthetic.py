"""A small, format-conformant replay output folder (estimates.csv, events.jsonl,
summary.json) built from known signals, for tests and for trying the report without
a log. The numbers in summary.json are computed from the rows written, the way the
replay scores (RMS / max of estimate minus reference over rows with both, and the
fraction of rows with an estimate)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Dict, List

import numpy as np


def write_synthetic_outputs(out_dir: Path, duration_s: float = 60.0, rate_hz: float = 20.0,
                            seed: int = 0, with_accel: bool = True) -> Path:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    t = 100.0 + np.arange(0.0, duration_s, 1.0 / rate_hz)
    n = len(t)
    roll = 30.0 * np.sin(2 * np.pi * t / 20.0)
    pitch = 5.0 + 3.0 * np.sin(2 * np.pi * t / 13.0)
    yaw = (90.0 + 4.0 * (t - t[0])) % 360.0
    fail_at = t[0] + 0.5 * duration_s
    ahrs_ok = t < fail_at
    cols: Dict[str, np.ndarray] = {
        "time_boot_s": t, "log_time_s": 1.5e9 + t,
        "ref_roll_deg": roll, "ref_pitch_deg": pitch, "ref_yaw_deg": (yaw + 180) % 360 - 180,
        "roll_yaw_rate_deg": roll + rng.normal(0, 2.0, n),
        "roll_track_rate_deg": roll + rng.normal(0, 1.0, n),
        "pitch_accel_deg": pitch + rng.normal(0, 1.5, n),
        "heading_gps_wind_deg": (yaw + rng.normal(0, 8.0, n)) % 360.0,
        "ekf_roll_deg": roll + rng.normal(0, 0.5, n),
        "ekf_pitch_deg": pitch + rng.normal(0, 0.5, n),
        "ekf_yaw_deg": (yaw + rng.normal(0, 2.0, n) + 180) % 360 - 180,
        "accel_bandwidth_hz": np.where(ahrs_ok, 4.0, 2.5) + 0.2 * np.sin(t),
        "accel_delay_s": np.where(ahrs_ok, 0.04, 0.06),
    }
    cols["pitch_accel_deg"][: int(0.1 * n)] = np.nan  # not available while warming up
    cols["roll_deg"] = np.where(ahrs_ok, roll, cols["roll_track_rate_deg"])
    cols["pitch_deg"] = np.where(ahrs_ok, pitch, cols["pitch_accel_deg"])
    cols["heading_deg"] = np.where(ahrs_ok, yaw, cols["heading_gps_wind_deg"])
    if with_accel:
        vib = 3.0 * np.sin(2 * np.pi * 7.0 * t) + rng.normal(0, 0.5, n)
        cols["accel_raw_x_m_s2"] = 0.3 * np.sin(t) + vib
        cols["accel_filt_x_m_s2"] = 0.3 * np.sin(t) + 0.05 * vib
    labels = {"roll_source": np.where(ahrs_ok, "ahrs", "roll_track_rate"),
              "pitch_source": np.where(ahrs_ok, "ahrs", "pitch_accel"),
              "heading_source": np.where(ahrs_ok, "ahrs", "heading_gps_wind")}
    header = ["time_boot_s", "log_time_s", "roll_deg", "pitch_deg", "heading_deg",
              "roll_source", "pitch_source", "heading_source"]
    header += [c for c in cols if c not in header]
    with (out_dir / "estimates.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        for i in range(n):
            row: List[str] = []
            for c in header:
                if c in labels:
                    row.append(str(labels[c][i]))
                else:
                    v = cols[c][i]
                    row.append("" if not math.isfinite(v) else f"{v:.6f}")
            writer.writerow(row)
    # score from what was written (rounded), like the replay does from its rows
    written = {c: np.array([float(f"{v:.6f}") if math.isfinite(v) else math.nan for v in cols[c]])
               for c in cols}
    ref_of = {"roll": "ref_roll_deg", "pitch": "ref_pitch_deg", "heading": "ref_yaw_deg"}
    scored = {}
    for c, axis in (("roll_yaw_rate_deg", "roll"), ("roll_track_rate_deg", "roll"),
                    ("pitch_accel_deg", "pitch"), ("heading_gps_wind_deg", "heading"),
                    ("ekf_roll_deg", "roll"), ("ekf_pitch_deg", "pitch"), ("ekf_yaw_deg", "heading"),
                    ("roll_deg", "roll"), ("pitch_deg", "pitch"), ("heading_deg", "heading")):
        err = written[c] - written[ref_of[axis]]
        if axis == "heading":
            err = (err + 180.0) % 360.0 - 180.0
        ok = np.isfinite(err)
        scored[c] = {"rms_deg": float(np.sqrt(np.mean(err[ok] ** 2))),
                     "max_deg": float(np.max(np.abs(err[ok]))),
                     "availability": float(np.isfinite(written[c]).mean())}
    events = [{"time_boot_s": float(t[0]), "sensor": s, "state": "ok", "reason": "data arriving"}
              for s in ("imu", "gps", "mag", "airspeed", "ahrs")]
    events += [{"time_boot_s": round(fail_at + 0.4, 6), "sensor": "ahrs", "state": "suspect",
                "reason": "attitude stale for 0.4 s"},
               {"time_boot_s": round(fail_at + 1.0, 6), "sensor": "ahrs", "state": "failed",
                "reason": "attitude stale for 1.0 s"}]
    with (out_dir / "events.jsonl").open("w") as handle:
        for event in events:
            handle.write(json.dumps(event) + "\n")
    summary = {"input": "synthetic.tlog", "messages_read": 12 * n, "bad_frames": 0,
               "flight_duration_s": float(t[-1] - t[0]), "wall_time_s": 1.0,
               "realtime_factor": float(t[-1] - t[0]),
               "estimators": scored,
               "injections": [{"sensor": "ahrs", "mode": "loss", "value": None,
                               "start_s": 0.5 * duration_s, "end_s": None}]}
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return out_dir
