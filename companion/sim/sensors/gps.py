"""GNSS receiver: fixes at 5-10 Hz, each describing the state ``latency_s`` before it
is reported; position error = slowly wandering (Gauss-Markov) + white; velocity
error white; course and ground speed computed from the *measured* velocity
(course = atan2(vE, vN), as a receiver does). Scheduled outages report no fix.

``speed_acc_m_s`` is the velocity error's own 1σ (``vel_noise_m_s``): the EKF sizes the
GNSS-gravity noise and so the tilt covariance by it (``ekf/gnss_gravity.py``). It was
2 × that, which made the EKF's roll σ twice its error on every simulated flight; the
real logs at hand carry no ``vel_acc`` (MAVLink 1 frames; the rebuilt alfa_2hz has 0),
so the EKF's ``gnss_r_vel_m_s`` applies there (issue 13, docs/ekf.md "σ on the
simulated flights")."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..scenario import Failure, GpsSection
from .common import gauss_markov

EARTH_RADIUS_M = 6378137.0


def simulate_gps(trace, p: GpsSection, rng: np.random.Generator,
                 failures: Sequence[Failure] = ()) -> dict:
    step = int(round(1.0 / (p.rate_hz * trace.dt)))
    lag = int(round(p.latency_s / trace.dt))
    meas_idx = np.arange(0, trace.n - lag, step)
    n = meas_idx.size
    T = 1.0 / p.rate_hz
    drift = gauss_markov(rng, n, T, p.pos_drift_m, p.pos_drift_correlation_s, 3)
    drift[:, 2] *= p.alt_noise_factor
    white = rng.normal(0.0, p.pos_noise_m, (n, 3))
    white[:, 2] *= p.alt_noise_factor
    err = drift + white
    lat = trace["lat_rad"][meas_idx] + err[:, 0] / EARTH_RADIUS_M
    lon = trace["lon_rad"][meas_idx] + err[:, 1] / (EARTH_RADIUS_M * np.cos(trace["lat_rad"][meas_idx]))
    alt = trace["alt_msl_m"][meas_idx] - err[:, 2]
    vel = np.column_stack([trace["vn"][meas_idx], trace["ve"][meas_idx], trace["vd"][meas_idx]])
    vel = vel + rng.normal(0.0, p.vel_noise_m_s, (n, 3)) * np.array([1.0, 1.0, p.alt_noise_factor])
    ground_speed = np.hypot(vel[:, 0], vel[:, 1])
    course = np.mod(np.arctan2(vel[:, 1], vel[:, 0]), 2 * math.pi)
    report_idx = meas_idx + lag
    t_report = trace["t"][report_idx]
    fix = np.full(n, 3, dtype=int)
    sats = np.clip(p.satellites + np.round(rng.normal(0, 0.7, n)).astype(int), 6, 30)
    for f in failures:
        if f.kind == "gps_outage":
            on = (t_report >= f.start_s) & (
                t_report < (f.start_s + f.duration_s if f.duration_s else np.inf))
            fix[on] = 1
            sats[on] = rng.integers(0, 4, int(on.sum()))
    return {
        "meas_idx": meas_idx, "report_idx": report_idx, "fix_type": fix, "satellites": sats,
        "lat_rad": lat, "lon_rad": lon, "alt_msl_m": alt, "vel_ned": vel,
        "ground_speed": ground_speed, "course_rad": course,
        "h_acc_m": np.full(n, math.hypot(p.pos_drift_m, p.pos_noise_m) * 1.5),
        "v_acc_m": np.full(n, math.hypot(p.pos_drift_m, p.pos_noise_m) * 1.5 * p.alt_noise_factor),
        "speed_acc_m_s": np.full(n, p.vel_noise_m_s),
        "hdop": np.full(n, p.hdop),
    }
