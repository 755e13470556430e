"""The ground-truth sidecar ``FLIGHT.truth.csv``: one row per IMU sample, so each row
aligns with one RAW_IMU / HIGHRES_IMU message (same ``time_boot_s``)."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Dict, List, Sequence

import numpy as np

from ..physics import RHO0
from .scenario import Failure

#: column -> description (documented in docs/simulation.md)
COLUMNS = {
    "time_boot_s": "autopilot clock of the IMU sample, s (RAW_IMU time_usec / 1e6)",
    "roll_deg": "true roll", "pitch_deg": "true pitch", "yaw_deg": "true heading, 0-360",
    "track_deg": "course over ground, 0-360", "ground_speed_m_s": "horizontal ground speed",
    "tas_m_s": "true airspeed", "ias_m_s": "equivalent airspeed TAS*sqrt(rho/rho0)",
    "aoa_deg": "angle of attack", "sideslip_deg": "sideslip angle",
    "fpa_deg": "flight-path angle (ground-referenced) atan2(-vD, |vH|)",
    "wind_n_m_s": "air-mass velocity north incl. turbulence (towards)",
    "wind_e_m_s": "air-mass velocity east incl. turbulence (towards)",
    "wind_steady_n_m_s": "steady wind north (altitude profile)",
    "wind_steady_e_m_s": "steady wind east (altitude profile)",
    "vn_m_s": "ground velocity north", "ve_m_s": "ground velocity east", "vd_m_s": "ground velocity down",
    "p_deg_s": "true body roll rate", "q_deg_s": "true body pitch rate", "r_deg_s": "true body yaw rate",
    "fx_m_s2": "true specific force x (body FRD)", "fy_m_s2": "true specific force y",
    "fz_m_s2": "true specific force z",
    "lat_deg": "latitude", "lon_deg": "longitude", "alt_msl_m": "altitude MSL",
    "engine_rpm": "engine RPM", "throttle": "throttle command 0-1",
    "vib_freq_hz": "frequency of the strongest vibration component applied to the IMU",
    "vib_amp_m_s2": "its amplitude as sensed (after the IMU low-pass)",
    "phase": "manoeuvre being flown",
    "failure": "active scheduled failures, ';'-separated (empty: none)",
}


def truth_rows(trace, idx: np.ndarray, vibration: Dict, failures: Sequence[Failure]) -> Dict[str, np.ndarray]:
    a = trace.arrays
    deg = np.degrees
    vn, ve, vd = a["vn"][idx], a["ve"][idx], a["vd"][idx]
    vh = np.hypot(vn, ve)
    t = a["t"][idx]
    cols = {
        "time_boot_s": t + trace.boot_time_s,
        "roll_deg": deg(a["roll"][idx]), "pitch_deg": deg(a["pitch"][idx]),
        "yaw_deg": np.mod(deg(a["yaw"][idx]), 360.0),
        "track_deg": np.mod(deg(np.arctan2(ve, vn)), 360.0), "ground_speed_m_s": vh,
        "tas_m_s": a["tas"][idx], "ias_m_s": a["tas"][idx] * np.sqrt(a["rho"][idx] / RHO0),
        "aoa_deg": deg(a["alpha"][idx]), "sideslip_deg": deg(a["beta"][idx]),
        "fpa_deg": deg(np.arctan2(-vd, vh)),
        "wind_n_m_s": a["wind_n"][idx], "wind_e_m_s": a["wind_e"][idx],
        "wind_steady_n_m_s": a["wind_steady_n"][idx], "wind_steady_e_m_s": a["wind_steady_e"][idx],
        "vn_m_s": vn, "ve_m_s": ve, "vd_m_s": vd,
        "p_deg_s": deg(a["p"][idx]), "q_deg_s": deg(a["q"][idx]), "r_deg_s": deg(a["r"][idx]),
        "fx_m_s2": a["fx"][idx], "fy_m_s2": a["fy"][idx], "fz_m_s2": a["fz"][idx],
        "lat_deg": deg(a["lat_rad"][idx]), "lon_deg": deg(a["lon_rad"][idx]),
        "alt_msl_m": a["alt_msl_m"][idx],
        "engine_rpm": a["rpm"][idx], "throttle": a["throttle"][idx],
        "vib_freq_hz": vibration["freq_hz"][idx], "vib_amp_m_s2": vibration["amp_m_s2"][idx],
        "phase": np.array(trace.phase_names, dtype=object)[a["phase"][idx]],
    }
    active: List[List[str]] = [[] for _ in range(idx.size)]
    for f in failures:
        on = np.nonzero((t >= f.start_s) & (t < (f.start_s + f.duration_s if f.duration_s else np.inf)))[0]
        for k in on:
            active[k].append(f.kind)
    cols["failure"] = np.array([";".join(x) for x in active], dtype=object)
    return cols


def write_truth_csv(path: Path, cols: Dict[str, np.ndarray]) -> None:
    names = list(COLUMNS)
    text = ("phase", "failure")
    fmt = ",".join("%s" if k in text else "%.6f" if k == "time_boot_s"
                   else "%.7f" if k in ("lat_deg", "lon_deg") else "%.4f" for k in names)
    columns = [list(cols[k]) if k in text else np.asarray(cols[k], dtype=float).tolist()
               for k in names]
    # one %-format per row (not per cell): the 10-minute 250 Hz flight stays fast
    lines = [fmt % row for row in zip(*columns)]
    with open(path, "w", newline="") as fh:
        fh.write(",".join(names) + "\n")
        if lines:
            fh.write("\n".join(lines) + "\n")


def read_truth_csv(path) -> Dict[str, np.ndarray]:
    """Read a truth sidecar back: numeric columns as float arrays, text as str arrays."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    out = {}
    for j, name in enumerate(header):
        vals = [r[j] for r in body]
        if name in ("phase", "failure"):
            out[name] = np.array(vals, dtype=object)
        else:
            out[name] = np.array(vals, dtype=float)
    return out


#: columns that wrap at 360 deg (interpolated on the unwrapped angle)
WRAPPING = ("yaw_deg", "track_deg")


def truth_at(truth: Dict[str, np.ndarray], time_boot_s, column: str) -> np.ndarray:
    """A truth column interpolated at autopilot times (e.g. a replay's ``time_boot_s``).

    Headings are interpolated unwrapped and returned in [0, 360); times outside the
    flight give NaN rather than a held value.
    """
    t = truth["time_boot_s"]
    x = np.asarray(time_boot_s, dtype=float)
    y = np.asarray(truth[column], dtype=float)
    if column in WRAPPING:
        out = np.mod(np.degrees(np.interp(x, t, np.unwrap(np.radians(y)))), 360.0)
    else:
        out = np.interp(x, t, y)
    return np.where((x >= t[0]) & (x <= t[-1]), out, np.nan)
