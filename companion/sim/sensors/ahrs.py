"""The autopilot's own attitude/navigation output (what ATTITUDE, GLOBAL_POSITION_INT,
VFR_HUD and WIND report): the true state, late by a small processing delay, plus a
slowly varying estimation error (Gauss-Markov) and white noise. During a GPS outage
the position error grows as a random walk (dead reckoning)."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..scenario import AhrsSection, Failure
from .common import gauss_markov


def attitude_error_field(trace, p: AhrsSection, rng: np.random.Generator) -> np.ndarray:
    """The AHRS's slowly varying attitude error (roll, pitch, yaw; rad) at every step,
    shared by every message that reports the attitude (ATTITUDE, VFR_HUD heading,
    GLOBAL_POSITION_INT hdg), as one estimator would produce it."""
    err = gauss_markov(rng, trace.n, trace.dt, [p.roll_pitch_error_deg, p.roll_pitch_error_deg,
                                                p.yaw_error_deg], p.error_correlation_s, 3)
    return np.radians(err)


def simulate_attitude(trace, idx: np.ndarray, p: AhrsSection, error: np.ndarray,
                      rng: np.random.Generator) -> dict:
    """Attitude output at steps ``idx``: truth ``delay_s`` earlier + error + white noise."""
    lag = int(round(p.delay_s / trace.dt))
    src = np.maximum(idx - lag, 0)
    err = error[src] + np.radians(rng.normal(0.0, p.noise_deg, (idx.size, 3)))
    roll = trace["roll"][src] + err[:, 0]
    pitch = trace["pitch"][src] + err[:, 1]
    yaw = np.mod(trace["yaw"][src] + err[:, 2], 2 * math.pi)
    rates = np.column_stack([trace["p"][src], trace["q"][src], trace["r"][src]])
    rates = rates + rng.normal(0.0, 0.002, rates.shape)
    return {"roll": roll, "pitch": pitch, "yaw": yaw, "rates": rates}


def simulate_navigation(trace, idx: np.ndarray, p: AhrsSection, rng: np.random.Generator,
                        failures: Sequence[Failure] = ()) -> dict:
    """Fused position/velocity and wind estimate at the steps ``idx``."""
    n = idx.size
    t = trace["t"][idx]
    dt_mean = float(np.mean(np.diff(t))) if n > 1 else trace.dt
    pos_err = gauss_markov(rng, n, dt_mean, 0.5, 30.0, 3)
    outage = np.zeros(n, dtype=bool)
    for f in failures:
        if f.kind == "gps_outage":
            outage |= (t >= f.start_s) & (t < (f.start_s + f.duration_s if f.duration_s else np.inf))
    if outage.any():  # dead reckoning: a random walk of ~0.5 m/sqrt(s) while the fix is gone
        steps = rng.normal(0.0, 0.5 * math.sqrt(dt_mean), (n, 3)) * outage[:, None]
        pos_err += np.cumsum(steps, axis=0) * outage[:, None]
    vel = np.column_stack([trace["vn"][idx], trace["ve"][idx], trace["vd"][idx]])
    vel = vel + rng.normal(0.0, 0.05, vel.shape)
    wind_err = gauss_markov(rng, n, dt_mean, p.wind_error_m_s, 30.0, 2)
    return {
        "lat_rad": trace["lat_rad"][idx] + pos_err[:, 0] / 6378137.0,
        "lon_rad": trace["lon_rad"][idx] + pos_err[:, 1] / (6378137.0 * np.cos(trace["lat_rad"][idx])),
        "alt_msl_m": trace["alt_msl_m"][idx] - pos_err[:, 2],
        "vel_ned": vel,
        "wind_ned": np.column_stack([trace["wind_steady_n"][idx] + wind_err[:, 0],
                                     trace["wind_steady_e"][idx] + wind_err[:, 1],
                                     np.zeros(n)]),
    }
