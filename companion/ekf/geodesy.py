"""GNSS geodetic position -> local NED (flat-Earth tangent plane at the first fix).

Good to well under a metre within tens of km of the origin, which is the scale of
one flight; the position EKF (eq. 23) works in this local NED frame.
"""

from __future__ import annotations

import math
from typing import Tuple

WGS84_A = 6378137.0
WGS84_E2 = 6.69437999014e-3


class LocalTangentPlane:
    """Converts geodetic latitude/longitude/altitude to NED metres about a fixed origin, and back."""

    def __init__(self, lat_rad: float, lon_rad: float, alt_m: float) -> None:
        self.lat0 = lat_rad
        self.lon0 = lon_rad
        self.alt0 = alt_m
        s = math.sin(lat_rad)
        den = 1.0 - WGS84_E2 * s * s
        self._r_north = WGS84_A * (1.0 - WGS84_E2) / den ** 1.5 + alt_m  # meridian
        self._r_east = (WGS84_A / math.sqrt(den) + alt_m) * math.cos(lat_rad)

    def to_ned(self, lat_rad: float, lon_rad: float, alt_m: float) -> Tuple[float, float, float]:
        dlon = (lon_rad - self.lon0 + math.pi) % (2.0 * math.pi) - math.pi
        return ((lat_rad - self.lat0) * self._r_north,
                dlon * self._r_east,
                -(alt_m - self.alt0))

    def to_geodetic(self, north_m: float, east_m: float, down_m: float) -> Tuple[float, float, float]:
        return (self.lat0 + north_m / self._r_north,
                self.lon0 + east_m / self._r_east,
                self.alt0 - down_m)
