"""Small physics helpers the cross-checks share (ISA atmosphere, local NE, angles)."""

from __future__ import annotations

import math
from typing import Optional, Tuple

EARTH_RADIUS_M = 6_378_137.0
G = 9.80665
RHO0 = 1.225  # ISA sea-level density, kg/m³
P0 = 101_325.0
T0 = 288.15
R_AIR = 287.053


def wrap_pi(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def pressure_altitude_m(static_pressure_pa: Optional[float]) -> Optional[float]:
    """ISA troposphere pressure altitude, h = T0/L · (1 − (p/p0)^(R·L/g))."""
    if static_pressure_pa is None or not math.isfinite(static_pressure_pa) or static_pressure_pa <= 1000.0:
        return None
    return (T0 / 0.0065) * (1.0 - (static_pressure_pa / P0) ** 0.190263)


def density(static_pressure_pa: Optional[float], temperature_k: Optional[float]) -> float:
    """Air density from p and T (ideal gas); ISA sea level when either is missing."""
    if static_pressure_pa and temperature_k and 150.0 < temperature_k < 350.0 and \
            static_pressure_pa > 1000.0:
        return static_pressure_pa / (R_AIR * temperature_k)
    return RHO0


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


def tilt_compensated_heading(field_body, roll: float, pitch: float) -> Optional[float]:
    """Magnetic heading in [0, 2π) from a body-FRD field levelled with roll/pitch."""
    mx, my, mz = field_body
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    hx = mx * cp + (my * sr + mz * cr) * sp
    hy = my * cr - mz * sr
    if hx * hx + hy * hy < 1e-12:
        return None
    return math.atan2(-hy, hx) % (2.0 * math.pi)
