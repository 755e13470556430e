"""The health monitor's per-sample half: every sample to its validators (with its
own time) and to the cross-checks' sample buffers. ``component.py`` holds the
epoch half (verdicts, cross-checks, isolation, state machines)."""

from __future__ import annotations

import math
from typing import Dict, Optional, Tuple

from ..core import SensorCache
from ..samples import (AirDataSample, AttitudeSample, GpsSample, ImuSample, MagSample, Sample,
                       VehicleSample)
from .geo import RHO0, local_ne, pressure_altitude_m
from .validators import SignalValidator

_AHRS_SOURCES = ("ATTITUDE", "ATTITUDE_QUATERNION", "ATT")
_isfinite = math.isfinite
#: a baro constant since its first sample while the vehicle moved this long is a
#: placeholder field, not a barometer
BARO_PLACEHOLDER_MOVING_S = 2.0


class SampleIntake:
    """``observe`` of :class:`~.component.HealthMonitor` and its per-type handlers.

    A mixin: it reads the monitor's ``config``, ``specs``, ``validators``,
    ``innovation`` and ``checks``; :meth:`_init_intake` sets its own state."""

    def _init_intake(self) -> None:
        self._enabled = self.config.enabled
        self._gps_origin: Optional[Tuple[float, float]] = None
        self._mag_instance: Optional[int] = None
        self._yaw_unwrapped: Optional[float] = None
        self._yaw_last: Optional[float] = None
        self._innov_seen: Optional[tuple] = None
        self._first_sample_t: Optional[float] = None
        #: the newest sample time seen (the receiver's "now" when a sample arrives)
        self._newest_t = -math.inf
        #: gaps of the whole link (start, end) not yet reported as an event
        self.link_gaps: list = []
        #: all-zero magnetometer fields seen (a placeholder: no magnetometer)
        self._mag_placeholders = 0
        #: baro streams -> first value, until the value first changes (a field that
        #: never changed since the first sample is a placeholder: the PX4 sample log
        #: carries a constant baro_alt_meter and has no barometer)
        self._baro_first: Dict[str, object] = {}
        self._baro_varied: set = set()
        self._baro_moving_s = 0.0
        self._baro_last_t: Optional[float] = None
        #: IMU stream -> its (imu, accel, gyro) validators
        self._imu_validators: Dict[str, Tuple[SignalValidator, ...]] = {}
        self._base_handlers = ((ImuSample, self._on_imu), (MagSample, self._on_mag),
                               (GpsSample, self._on_gps), (AirDataSample, self._on_air),
                               (AttitudeSample, self._on_ahrs), (VehicleSample, self._on_vehicle))
        self._handlers: Dict[type, object] = dict(self._base_handlers)

    def _validator(self, sensor: str, stream: str) -> SignalValidator:
        streams = self.validators[sensor]
        v = streams.get(stream)
        if v is None:
            v = streams[stream] = SignalValidator(f"{sensor}:{stream}", self.specs[sensor])
        return v

    def _put(self, sensor: str, stream: str, t: float, values, gate: bool = True,
             range_values=None) -> None:
        if t is None or not _isfinite(t):
            return
        v = self._validator(sensor, stream)
        v.put(t, values, gate, range_values)
        v.heard(self._newest_t)  # a late sample: the stream is late, not silent

    def observe(self, sample: Sample, cache: SensorCache) -> None:
        if not self._enabled:
            return
        t = sample.time_s
        if t is not None and t > self._newest_t:  # (NaN compares False)
            if self._first_sample_t is None:
                self._first_sample_t = t
            elif t - self._newest_t > self.config.min_timeout_s:
                self._link_gap(self._newest_t, t)
            self._newest_t = t
        # one dict look-up by type instead of an isinstance chain here and another
        # in the cross-checks (every sample of every stream comes through)
        handler = self._handlers.get(type(sample))
        if handler is None:
            handler = self._handler_for(type(sample))
        handler(sample, t, cache.primary_imu_instance)

    def _link_gap(self, start: float, end: float) -> None:
        """Nothing at all arrived between ``start`` and ``end``. Longer than the
        shortest timeout of the streams with data, it is a dropout of the whole link
        (or of the autopilot), which no single sensor caused: every stream's silence
        is credited with the gap (its silence before and after still counts), and
        the gap is reported once as a link event (issue 14: a 2 s dropout of all
        telemetry failed every sensor)."""
        streams = [v for per in self.validators.values() for v in per.values() if v.has_data]
        if not streams or end - start <= min(v.timeout_s() for v in streams):
            return
        for v in streams + [self.innovation]:
            since = v.silent_since_s()
            if since is not None:
                v.arrivals.credit(since, end - start)
        self.link_gaps.append((start, end))

    def _handler_for(self, cls: type):
        """The sample handler of a type not seen before (a subclass, or a type the
        monitor does not judge), remembered."""
        for base, handler in self._base_handlers:
            if issubclass(cls, base):
                break
        else:
            handler = self._on_other
        self._handlers[cls] = handler
        return handler

    def _on_imu(self, sample: ImuSample, t: float, primary: Optional[int]) -> None:
        if (primary is None or sample.instance == primary) and t is not None and _isfinite(t):
            key = sample.source or "imu"
            trio = self._imu_validators.get(key)
            if trio is None:
                trio = self._imu_validators[key] = (self._validator("imu", key),
                                                    self._validator("accel", key),
                                                    self._validator("gyro", key))
            moving = self._moving(t)
            trio[0].put(t, ())
            trio[1].put(t, sample.specific_force_m_s2, moving)
            trio[2].put(t, sample.gyro_rad_s, moving)
        self.checks.buffers.add_imu(sample, primary)

    def _on_mag(self, sample: MagSample, t: float, primary: Optional[int]) -> None:
        if self._mag_instance is None:
            self._mag_instance = sample.instance  # first seen is primary (like the IMU)
        if sample.instance == self._mag_instance:
            if _placeholder(sample.field_gauss) and not self.validators["mag"]:
                self._mag_placeholders += 1  # no magnetometer fitted: not data
            else:
                self._put("mag", sample.source or "mag", t, sample.field_gauss,
                          gate=self._moving(t))
        self.checks.buffers.add_mag(sample, self._mag_instance)

    def _on_gps(self, sample: GpsSample, t: float, primary: Optional[int]) -> None:
        if sample.instance == 0 and sample.has_fix and sample.lat_rad is not None \
                and sample.lon_rad is not None:
            if self._gps_origin is None and _isfinite(sample.lat_rad) and _isfinite(sample.lon_rad):
                self._gps_origin = (sample.lat_rad, sample.lon_rad)
            if self._gps_origin is not None:
                try:
                    n, e = local_ne(sample.lat_rad, sample.lon_rad, self._gps_origin)
                except (ValueError, OverflowError):
                    n = e = math.nan
                # only the fields this receiver sends (a missing course is no fault)
                values = (n, e) + ((sample.alt_msl_m,) if sample.alt_msl_m is not None else ()) \
                    + tuple(sample.vel_ne_m_s or ())
                speed = sample.ground_speed_m_s
                moving = speed is not None and _isfinite(speed) and speed > 3.0
                self._put("gps", sample.source or "gps", t, values, gate=moving)
        self.checks.observe_gps(sample)
        innov = self.checks.innovation
        if innov is not None and innov is not self._innov_seen:
            self._innov_seen = innov
            self.innovation.put(t, innov)

    def _on_air(self, sample: AirDataSample, t: float, primary: Optional[int]) -> None:
        key = sample.source or "air"
        speed = _airspeed_of(sample)
        if speed is not None:
            self._put("airspeed", key, t, (speed,))
        p = sample.static_pressure_pa
        h_static = pressure_altitude_m(p) if p is not None else None
        h = h_static if p is not None else sample.baro_alt_m
        if p is not None or sample.baro_alt_m is not None:
            moving = self._moving(t)
            if self._baro_varies(key, h, t, moving):
                self._put("baro", key, t, (h,), gate=moving)
        self.checks.buffers.add_air(sample, h_static)  # (the altitude computed once)

    def _on_ahrs(self, sample: AttitudeSample, t: float, primary: Optional[int]) -> None:
        if sample.source in _AHRS_SOURCES or not sample.source:
            self._put("ahrs", sample.source or "ahrs", t,
                      (sample.roll_rad, sample.pitch_rad, self._unwrap(sample.yaw_rad)),
                      range_values=(sample.roll_rad, sample.pitch_rad, sample.yaw_rad))
        self.checks.buffers.add_ahrs(sample)

    def _on_vehicle(self, sample: VehicleSample, t: float, primary: Optional[int]) -> None:
        self.checks.vehicle.observe(sample)

    def _on_other(self, sample: Sample, t: float, primary: Optional[int]) -> None:
        """A sample the monitor does not judge (wind, aero angles …)."""

    def _baro_varies(self, stream: str, h, t: float, moving: bool) -> bool:
        """False while a baro stream still repeats its very first value (not data
        yet). Decided once ``absent_after_s`` has passed: constant while the vehicle
        moved for ``BARO_PLACEHOLDER_MOVING_S`` → a placeholder (absent); constant at
        rest → a quantised barometer at rest, accepted (issue 14)."""
        if stream in self._baro_varied:
            return True
        first = self._baro_first.setdefault(stream, (h, t))
        if h != first[0]:
            self._baro_varied.add(stream)
            return True
        if moving and self._baro_last_t is not None:
            self._baro_moving_s += min(max(t - self._baro_last_t, 0.0), 1.0)
        self._baro_last_t = t
        if t - first[1] >= self.config.absent_after_s and \
                self._baro_moving_s < BARO_PLACEHOLDER_MOVING_S:
            self._baro_varied.add(stream)
            return True
        return False

    def _moving(self, t: float) -> bool:
        """Whether the vehicle moves now (a quantised sensor at rest may repeat its
        value exactly: that is not "stuck"; issue 14). Moving = rotating faster
        than 0.05 rad/s, or a GPS fix younger than 2 s with more than 1 m/s
        horizontal or 0.5 m/s vertical speed. Without GPS only rotation counts."""
        buf = self.checks.buffers
        hist = buf.gyro_hist
        if hist:
            w = hist[-1][1]
            if w[0] * w[0] + w[1] * w[1] + w[2] * w[2] > 0.05 ** 2:
                return True
        gps = buf.gps_hist
        g = gps[-1] if gps else None
        if g is None or t - g[0] > 2.0 or g[4] is None:
            return False
        return math.hypot(g[4], g[5]) > 1.0 or (g[6] is not None and abs(g[6]) > 0.5)

    def _unwrap(self, yaw: float) -> float:
        if yaw is None or not math.isfinite(yaw):
            return yaw
        if self._yaw_last is None:
            self._yaw_unwrapped = yaw
        else:
            self._yaw_unwrapped += (yaw - self._yaw_last + math.pi) % (2 * math.pi) - math.pi
        self._yaw_last = yaw
        return self._yaw_unwrapped


def _placeholder(field) -> bool:
    """All-zero magnetometer fields: what RAW_IMU sends without a magnetometer."""
    return field is not None and len(field) == 3 and field[0] == 0.0 and field[1] == 0.0 \
        and field[2] == 0.0


def _airspeed_of(a: AirDataSample) -> Optional[float]:
    if a.ias_m_s is not None:
        return a.ias_m_s
    if a.tas_m_s is not None:
        return a.tas_m_s
    if a.diff_pressure_pa is not None:
        dp = a.diff_pressure_pa
        if not math.isfinite(dp):
            return dp
        return math.sqrt(2.0 * max(dp, 0.0) / RHO0)  # indicated airspeed, q = ½ρ0·V²
    return None
