"""Magnetometer: the Earth field (declination, inclination) rotated into body FRD,
through residual soft-iron (a matrix near identity) and hard-iron (an offset) errors,
plus white noise and scheduled interference (an extra body-frame field)."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..scenario import Failure, MagSection
from .common import nav_to_body


def earth_field_ned(p: MagSection) -> np.ndarray:
    inc, dec = math.radians(p.inclination_deg), math.radians(p.declination_deg)
    h = p.field_gauss * math.cos(inc)
    return np.array([h * math.cos(dec), h * math.sin(dec), p.field_gauss * math.sin(inc)])


def simulate_mag(trace, idx: np.ndarray, p: MagSection, rng: np.random.Generator,
                 failures: Sequence[Failure] = ()) -> np.ndarray:
    rot = nav_to_body(trace["roll"][idx], trace["pitch"][idx], trace["yaw"][idx])
    body = rot.apply(earth_field_ned(p))
    soft = np.eye(3) + rng.normal(0.0, p.soft_iron_sigma, (3, 3))
    soft = 0.5 * (soft + soft.T)  # soft iron is symmetric
    out = body @ soft.T + np.asarray(p.hard_iron_gauss) + rng.normal(0.0, p.noise_gauss, body.shape)
    t = trace["t"][idx]
    for f in failures:
        if f.kind == "mag_interference":
            on = (t >= f.start_s) & (t < (f.start_s + f.duration_s if f.duration_s else np.inf))
            vec = np.asarray(f.vector, dtype=float)
            if not vec.any():
                vec = np.array([0.15, -0.1, 0.2])
            # a slowly varying disturbance (e.g. a servo or current loop switching)
            wobble = 1.0 + 0.3 * np.sin(2 * math.pi * 0.2 * (t - f.start_s))
            out[on] += wobble[on, None] * vec[None, :]
    return out
