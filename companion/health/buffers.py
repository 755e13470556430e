"""The recent samples every cross-check reads: IMU, GPS, baro and airspeed history.

Filled from ``HealthMonitor.observe`` with each sample's own time; the checks read
these buffers directly (not ``frame.usable``), so a failed sensor keeps being
judged and can recover.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Deque, Optional, Tuple

from ..samples import AirDataSample, AttitudeSample, GpsSample, ImuSample, MagSample
from .checkbase import finite3
from .geo import RHO0, air_density_kg_m3, density, local_ne, pressure_altitude_m
from .timed_ring import TimedRing

_isfinite = math.isfinite
#: ``add_air`` without a pressure altitude from its caller
_UNSET = object()
#: one GPS history entry: (t, n, e, alt, vn, ve, vd|None)
GpsEntry = tuple


class SampleBuffers:
    """Recent primary-instance samples, in the units the checks use (SI, NED)."""

    def __init__(self) -> None:
        self.gyro_hist: Deque[Tuple[float, Tuple[float, float, float]]] = deque(maxlen=400)
        self.accel_hist: Deque[Tuple[float, Tuple[float, float, float]]] = deque(maxlen=400)
        self.imu1: Optional[ImuSample] = None
        self.gps_hist: Deque[GpsEntry] = deque(maxlen=60)
        #: (t, pressure altitude) pairs, also as arrays (``TimedRing.window``)
        self.baro_hist = TimedRing(200)
        self.tas: Optional[Tuple[float, float]] = None  # (t, m/s)
        self.mag: Optional[MagSample] = None
        self.origin: Optional[Tuple[float, float]] = None
        self._has_static = False
        #: the latest density from a message with p and T (SCALED_PRESSURE): VFR_HUD
        #: carries the IAS alone, and converting it at sea-level density made the
        #: airspeed alternate by TAS − IAS (2.3 m/s at 900 m) between the two streams
        self._rho: Optional[float] = None
        #: recent AHRS attitudes (t, (roll, pitch, yaw)): a window-mean check rotates
        #: with the attitude at the window's centre, not the latest one
        self.ahrs_hist: Deque[Tuple[float, Tuple[float, float, float]]] = deque(maxlen=100)

    def add_ahrs(self, a: AttitudeSample) -> None:
        if a.source not in ("ATTITUDE", "ATTITUDE_QUATERNION", "ATT"):
            return
        if finite3((a.roll_rad, a.pitch_rad, a.yaw_rad)) and \
                (not self.ahrs_hist or a.time_s > self.ahrs_hist[-1][0]):
            self.ahrs_hist.append((a.time_s, (a.roll_rad, a.pitch_rad, a.yaw_rad)))

    def add_imu(self, sample: ImuSample, primary_imu: Optional[int]) -> None:
        if primary_imu is None or sample.instance == primary_imu:
            # finite3, inlined (every primary IMU sample, two vectors)
            w = sample.gyro_rad_s
            if w is not None and len(w) == 3:
                a, b, c = w
                if a is not None and b is not None and c is not None and \
                        _isfinite(a) and _isfinite(b) and _isfinite(c):
                    self.gyro_hist.append((sample.time_s, w))
            f = sample.specific_force_m_s2
            if f is not None and len(f) == 3:
                a, b, c = f
                if a is not None and b is not None and c is not None and \
                        _isfinite(a) and _isfinite(b) and _isfinite(c):
                    self.accel_hist.append((sample.time_s, f))
        elif sample.instance == 1 or self.imu1 is None or sample.instance == self.imu1.instance:
            self.imu1 = sample

    def add_mag(self, sample: MagSample, mag_instance: Optional[int]) -> None:
        if mag_instance is not None and sample.instance != mag_instance:
            return
        # only a physically possible field (|B| 0.05-2 G, as the validator's range):
        # a single corrupted frame must not reach the field checks
        b = sample.field_gauss
        if finite3(b) and 0.05 <= math.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]) <= 2.0:
            self.mag = sample

    def add_gps(self, g: GpsSample) -> Optional[Tuple[GpsEntry, Optional[GpsEntry]]]:
        """Append a valid primary fix; returns ``(entry, previous entry)``, or None
        when the fix was not used (no fix, non-finite, duplicate or reordered)."""
        if g.instance != 0 or not g.has_fix or g.lat_rad is None or g.lon_rad is None:
            return None
        if not (math.isfinite(g.lat_rad) and math.isfinite(g.lon_rad)):
            return None
        if self.origin is None:
            self.origin = (g.lat_rad, g.lon_rad)
        n, e = local_ne(g.lat_rad, g.lon_rad, self.origin)
        vel = g.vel_ne_m_s
        vd = g.vel_ned_m_s[2] if g.vel_ned_m_s is not None else None
        prev = self.gps_hist[-1] if self.gps_hist else None
        if prev is not None and g.time_s <= prev[0]:
            return None  # duplicate or reordered fix
        if prev is not None and g.time_s - prev[0] > 2.0:
            self.gps_hist.clear()
        entry = (g.time_s, n, e, g.alt_msl_m, vel[0] if vel else None,
                 vel[1] if vel else None, vd)
        self.gps_hist.append(entry)
        return entry, prev

    def add_air(self, a: AirDataSample, static_altitude_m: object = _UNSET) -> None:
        """An air-data sample; ``static_altitude_m``: its pressure altitude when the
        caller has it already (``pressure_altitude_m`` of its static pressure)."""
        rho_own = air_density_kg_m3(a.static_pressure_pa, a.temperature_k)
        if rho_own is not None:
            self._rho = rho_own
        rho = self._rho if self._rho is not None else density(None, None)
        tas = None
        if a.tas_m_s is not None and math.isfinite(a.tas_m_s):
            tas = a.tas_m_s
        elif a.diff_pressure_pa is not None and math.isfinite(a.diff_pressure_pa):
            tas = math.sqrt(2.0 * max(a.diff_pressure_pa, 0.0) / rho)  # Bernoulli, q = ½ρV²
        elif a.ias_m_s is not None and math.isfinite(a.ias_m_s):
            tas = a.ias_m_s * math.sqrt(RHO0 / rho)  # EAS -> TAS
        if tas is not None:
            self.tas = (a.time_s, tas)
        h = pressure_altitude_m(a.static_pressure_pa) if static_altitude_m is _UNSET \
            else static_altitude_m
        if h is None and a.static_pressure_pa is None and a.baro_alt_m is not None and \
                math.isfinite(a.baro_alt_m) and not self._has_static:
            h = a.baro_alt_m
        if a.static_pressure_pa is not None:
            self._has_static = True
        if h is not None and math.isfinite(a.time_s):  # (a NaN time would unsort the ring)
            if self.baro_hist and a.time_s <= self.baro_hist[-1][0]:
                return
            self.baro_hist.append((a.time_s, h))

    def latest_gps(self) -> Optional[GpsEntry]:
        return self.gps_hist[-1] if self.gps_hist else None
