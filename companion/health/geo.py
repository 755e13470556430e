"""What the cross-checks add to :mod:`companion.physics`: local NE offsets, NED→body
rotation and a density with a sea-level fallback (shared helpers re-exported)."""

from __future__ import annotations

import math
from typing import Optional, Tuple

from ..physics import G0 as G, RHO0, air_density_kg_m3, pressure_altitude_m, wrap_pi
from ..physics import tilt_compensated_heading  # noqa: F401  (re-exported for the checks)

EARTH_RADIUS_M = 6_378_137.0


def density(static_pressure_pa: Optional[float], temperature_k: Optional[float]) -> float:
    """Air density from p and T; ISA sea level when either is missing (the checks
    compare airspeeds, where a standard density beats no comparison)."""
    rho = air_density_kg_m3(static_pressure_pa, temperature_k)
    return RHO0 if rho is None else rho


def local_ne(lat_rad: float, lon_rad: float, origin: Tuple[float, float]) -> Tuple[float, float]:
    """North/east metres from ``origin`` (equirectangular; fine over tens of km)."""
    lat0, lon0 = origin
    north = (lat_rad - lat0) * EARTH_RADIUS_M
    east = wrap_pi(lon_rad - lon0) * EARTH_RADIUS_M * math.cos(lat0)
    return north, east


def body_from_ned(roll: float, pitch: float, yaw: float, v_ned) -> Tuple[float, float, float]:
    """Rotate a NED vector into body FRD (3-2-1 Euler angles): v_b = C_bn · v_n."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    n, e, d = v_ned
    x = cp * cy * n + cp * sy * e - sp * d
    y = (sr * sp * cy - cr * sy) * n + (sr * sp * sy + cr * cy) * e + sr * cp * d
    z = (cr * sp * cy + sr * sy) * n + (cr * sp * sy - sr * cy) * e + cr * cp * d
    return x, y, z
