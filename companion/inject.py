"""Fault injection: ``--inject SENSOR:MODE[=VALUE]@START[:END]`` (public syntax).

Times are seconds from the start of the log (the first sample's autopilot time,
after the time base), END optional (then the fault lasts to the end). Values are
SI: m/s² for accel, rad/s for gyro, m/s for airspeed, metres (and m/s for drift)
for baro and gps, radians for ahrs; magnetometer values are in microtesla (µT,
Earth's field is about 50 µT) since a tesla is far too large a unit for it.

Modes:

==========  =====================================================================
loss        the sensor's data stops (samples dropped; accel/gyro/airspeed, which
            share a message with other data, become NaN / absent fields)
stuck       the value freezes at what it was when the fault starts
bias=V      a constant V is added
drift=V     an offset growing at V per second is added
noise=V     white Gaussian noise of standard deviation V is added (seeded)
scale=V     the value is multiplied by V
jump=V      a step of V (gps: metres north; others: same as bias)
==========  =====================================================================

Sensors: ``imu``, ``accel``, ``gyro``, ``mag``, ``gps``, ``airspeed``, ``baro``,
``ahrs``. A ``baro`` fault moves the static pressure through its ISA altitude
(pressure -> altitude -> faulty altitude -> pressure), which the pipeline prefers to
``baro_alt_m``; its ``scale`` multiplies the altitude change since the fault's start
(h0 + (h − h0)·V), not the altitude above ISA sea level. Injection acts on what the pipeline sees; the replay keeps the original
recorded attitude for the ``ref_*`` columns and scoring.

Pure and deterministic: the noise generator is seeded from the spec text.
"""

from __future__ import annotations

import dataclasses
import math
import re
import zlib
from dataclasses import dataclass
from typing import Dict, Iterable, List, Optional, Sequence

import numpy as np

from .health_types import SENSORS
from .physics import RHO0, pressure_altitude_m, static_pressure_pa
from .samples import AirDataSample, AttitudeSample, GpsSample, ImuSample, MagSample, Sample

MODES = ("loss", "stuck", "bias", "drift", "noise", "scale", "jump")
MODES_WITH_VALUE = ("bias", "drift", "noise", "scale", "jump")
EARTH_RADIUS_M = 6_378_137.0
MICROTESLA_TO_GAUSS = 0.01

_SPEC = re.compile(
    r"^(?P<sensor>[a-z]+):(?P<mode>[a-z]+)(?:=(?P<value>[^@]+))?@(?P<start>[^:]+)(?::(?P<end>.+))?$")


class InjectionSpecError(ValueError):
    """A malformed ``--inject`` spec; the message says what is wrong."""


@dataclass(frozen=True)
class Injection:
    """One parsed ``--inject`` fault: sensor, mode, value and time window."""

    sensor: str
    mode: str
    value: Optional[float]
    start_s: float
    end_s: Optional[float]
    spec: str

    def active(self, t_rel: float) -> bool:
        return t_rel >= self.start_s and (self.end_s is None or t_rel < self.end_s)

    def to_json(self) -> dict:
        return {"spec": self.spec, "sensor": self.sensor, "mode": self.mode, "value": self.value,
                "start_s": self.start_s, "end_s": self.end_s}


def _number(text: str, what: str, spec: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InjectionSpecError(f"--inject {spec!r}: {what} {text!r} is not a number") from None
    if not math.isfinite(value):
        raise InjectionSpecError(f"--inject {spec!r}: {what} must be finite")
    return value + 0.0  # -0.0 -> 0.0 (numpy refuses noise scale -0.0: found by fuzzing)


def parse_injection(spec: str) -> Injection:
    """Parse one spec; raises :class:`InjectionSpecError` naming the problem."""
    text = spec.strip()
    match = _SPEC.match(text)
    if not match:
        raise InjectionSpecError(
            f"--inject {spec!r}: expected SENSOR:MODE[=VALUE]@START[:END], e.g. gps:loss@300:330")
    sensor, mode = match["sensor"], match["mode"]
    if sensor not in SENSORS:
        raise InjectionSpecError(f"--inject {spec!r}: unknown sensor {sensor!r} "
                                 f"(one of {', '.join(SENSORS)})")
    if mode not in MODES:
        raise InjectionSpecError(f"--inject {spec!r}: unknown mode {mode!r} (one of {', '.join(MODES)})")
    value = None
    if mode in MODES_WITH_VALUE:
        if match["value"] is None:
            raise InjectionSpecError(f"--inject {spec!r}: mode {mode} needs a value, e.g. {mode}=0.5")
        value = _number(match["value"], "value", spec)
        if mode == "noise" and value < 0:
            raise InjectionSpecError(f"--inject {spec!r}: noise standard deviation must be >= 0")
    elif match["value"] is not None:
        raise InjectionSpecError(f"--inject {spec!r}: mode {mode} takes no value")
    start = _number(match["start"], "start time", spec)
    end = _number(match["end"], "end time", spec) if match["end"] is not None else None
    if start < 0:
        raise InjectionSpecError(f"--inject {spec!r}: start time must be >= 0")
    if end is not None and end <= start:
        raise InjectionSpecError(f"--inject {spec!r}: end time {end:g} must be after start {start:g}")
    return Injection(sensor, mode, value, start, end, text)


def parse_injections(specs: Iterable[str]) -> List[Injection]:
    return [parse_injection(s) for s in specs]


class _Fault:
    """Runtime state of one injection: the frozen value for ``stuck``, the RNG."""

    def __init__(self, injection: Injection):
        self.injection = injection
        self.rng = np.random.default_rng(zlib.crc32(injection.spec.encode()))
        self.frozen: Dict[str, object] = {}

    def perturb(self, key: str, values: Sequence[float], t_in_fault: float) -> tuple:
        """Apply the fault to a tuple of same-unit values (``key`` names them for stuck)."""
        inj = self.injection
        mode = inj.mode
        if mode == "loss":
            return tuple(math.nan for _ in values)
        if mode == "stuck":
            return tuple(self.frozen.setdefault(key, tuple(values)))
        if mode in ("bias", "jump"):
            return tuple(v + inj.value for v in values)
        if mode == "drift":
            return tuple(v + inj.value * t_in_fault for v in values)
        if mode == "noise":
            return tuple(v + float(n) for v, n in zip(values, self.rng.normal(0.0, inj.value, len(values))))
        if mode == "scale":
            return tuple(v * inj.value for v in values)
        raise AssertionError(mode)  # parse_injection admits no other mode


class Injector:
    """Applies the active injections to each sample (time-ordered stream)."""

    def __init__(self, injections: Sequence[Injection]):
        self.faults = [_Fault(i) for i in injections]
        self._t0: Optional[float] = None
        self.applied = {i.spec: 0 for i in injections}

    def log_start_s(self) -> Optional[float]:
        return self._t0

    def set_log_start(self, t0: Optional[float]) -> None:
        """Count injection times from ``t0`` (another injector's origin: to act in step
        with it, as real-time playback does on the frames it forwards)."""
        self._t0 = t0

    def apply(self, sample: Sample) -> Optional[Sample]:
        """The sample as the pipeline should see it, or ``None`` if it is lost."""
        if not self.faults:
            return sample
        if self._t0 is None:
            self._t0 = sample.time_s
        t_rel = sample.time_s - self._t0
        for fault in self.faults:
            inj = fault.injection
            if not inj.active(t_rel):
                continue
            handler = _HANDLERS.get((inj.sensor, type(sample)))
            if handler is None:
                continue
            sample = handler(fault, sample, t_rel - inj.start_s)
            self.applied[inj.spec] += 1
            if sample is None:
                return None
        return sample


# -- per-sensor handlers ---------------------------------------------------------

def _imu(fault: _Fault, s: ImuSample, dt: float):
    if fault.injection.mode == "loss":
        return None
    return dataclasses.replace(s, specific_force_m_s2=fault.perturb("f", s.specific_force_m_s2, dt),
                               gyro_rad_s=fault.perturb("w", s.gyro_rad_s, dt))


def _accel(fault: _Fault, s: ImuSample, dt: float):
    return dataclasses.replace(s, specific_force_m_s2=fault.perturb("f", s.specific_force_m_s2, dt))


def _gyro(fault: _Fault, s: ImuSample, dt: float):
    return dataclasses.replace(s, gyro_rad_s=fault.perturb("w", s.gyro_rad_s, dt))


def _mag(fault: _Fault, s: MagSample, dt: float):
    if fault.injection.mode == "loss":
        return None
    inj = fault.injection
    if inj.mode in ("bias", "drift", "noise", "jump"):
        # value is in µT; the sample is in gauss.
        scaled = _Fault(dataclasses.replace(inj, value=inj.value * MICROTESLA_TO_GAUSS))
        scaled.rng = fault.rng
        return dataclasses.replace(s, field_gauss=scaled.perturb("b", s.field_gauss, dt))
    return dataclasses.replace(s, field_gauss=fault.perturb("b", s.field_gauss, dt))


def _gps(fault: _Fault, s: GpsSample, dt: float):
    inj = fault.injection
    if inj.mode == "loss":
        return None
    if inj.mode == "stuck":
        frozen = fault.frozen.setdefault("gps", s)
        return dataclasses.replace(frozen, time_s=s.time_s, log_time_s=s.log_time_s)
    if s.lat_rad is None or s.lon_rad is None:
        return s
    if inj.mode == "scale":  # a velocity scale error
        vel = s.vel_ned_m_s and tuple(v * inj.value for v in s.vel_ned_m_s)
        speed = s.ground_speed_m_s and s.ground_speed_m_s * inj.value
        return dataclasses.replace(s, vel_ned_m_s=vel, ground_speed_m_s=speed)
    (north,) = fault.perturb("n", (0.0,), dt)  # metres north (bias/jump/drift/noise)
    if inj.mode == "noise":
        (east,) = fault.perturb("e", (0.0,), dt)
        (up,) = fault.perturb("u", (0.0,), dt)
    else:
        east = up = 0.0
    lat = s.lat_rad + north / EARTH_RADIUS_M
    lon = s.lon_rad + east / (EARTH_RADIUS_M * max(math.cos(s.lat_rad), 1e-6))
    alt = None if s.alt_msl_m is None else s.alt_msl_m + up
    return dataclasses.replace(s, lat_rad=lat, lon_rad=lon, alt_msl_m=alt)


def _airspeed(fault: _Fault, s: AirDataSample, dt: float):
    if s.ias_m_s is None and s.tas_m_s is None and s.diff_pressure_pa is None:
        return s
    inj = fault.injection
    if inj.mode == "loss":
        return dataclasses.replace(s, ias_m_s=None, tas_m_s=None, diff_pressure_pa=None)
    if inj.mode == "stuck":
        frozen = fault.frozen.setdefault(f"air:{s.source}", (s.ias_m_s, s.tas_m_s, s.diff_pressure_pa))
        return dataclasses.replace(s, ias_m_s=frozen[0], tas_m_s=frozen[1], diff_pressure_pa=frozen[2])
    ias, tas, dp = s.ias_m_s, s.tas_m_s, s.diff_pressure_pa
    if ias is None and dp is not None:
        ias_from_dp = math.sqrt(2.0 * max(dp, 0.0) / RHO0)
        (new_ias,) = fault.perturb("v", (ias_from_dp,), dt)
        new_ias = max(new_ias, 0.0)
        return dataclasses.replace(s, diff_pressure_pa=0.5 * RHO0 * new_ias * new_ias)
    (new_ias,) = fault.perturb("v", (ias,), dt) if ias is not None else (None,)
    new_ias = None if new_ias is None else max(new_ias, 0.0)
    new_tas = None
    if tas is not None:
        ratio = new_ias / ias if (ias and new_ias is not None) else 1.0
        new_tas = tas * ratio
    new_dp = None
    if dp is not None:
        # a product, not ** 2: float ** raises OverflowError where * gives inf (fuzzing)
        ratio = (new_ias / ias) * (new_ias / ias) if (ias and new_ias is not None) else 1.0
        new_dp = dp * ratio
    return dataclasses.replace(s, ias_m_s=new_ias, tas_m_s=new_tas, diff_pressure_pa=new_dp)


def _scaled(h: float, h0: Optional[float], factor: float) -> float:
    """``h0 + (h - h0)·factor`` (``h·factor`` when the stream had no value at the start)."""
    return h * factor if h0 is None else h0 + (h - h0) * factor


def _baro(fault: _Fault, s: AirDataSample, dt: float):
    if s.baro_alt_m is None and s.static_pressure_pa is None and s.climb_rate_m_s is None:
        return s
    inj = fault.injection
    if inj.mode == "loss":
        return dataclasses.replace(s, baro_alt_m=None, static_pressure_pa=None, climb_rate_m_s=None)
    if inj.mode == "stuck":
        frozen = fault.frozen.setdefault(f"baro:{s.source}", (s.baro_alt_m, s.static_pressure_pa))
        return dataclasses.replace(s, baro_alt_m=frozen[0], static_pressure_pa=frozen[1],
                                   climb_rate_m_s=None if s.climb_rate_m_s is None else 0.0)
    # the pipeline prefers the static pressure's ISA altitude to baro_alt_m: the fault
    # acts on both (pressure -> altitude -> faulty altitude -> pressure)
    h_p = pressure_altitude_m(s.static_pressure_pa)
    if inj.mode == "scale":
        # altitude changes since the fault's start scaled (h' = h0 + (h - h0)·V, h0 at its
        # first sample, per stream): scaling from ISA sea level would add (V-1)·h0 at once,
        # a jump (75 m at 150 m, V 1.5), not the scale error of a sensor
        h0, a0 = fault.frozen.setdefault(f"baro0:{s.source}", (h_p, s.baro_alt_m))
        alt = None if s.baro_alt_m is None else _scaled(s.baro_alt_m, a0, inj.value)
        climb = None if s.climb_rate_m_s is None else s.climb_rate_m_s * inj.value
        new_h = None if h_p is None else _scaled(h_p, h0, inj.value)
    else:
        (delta_h,) = fault.perturb("h", (0.0,), dt)  # metres of apparent altitude change
        alt = None if s.baro_alt_m is None else s.baro_alt_m + delta_h
        new_h = None if h_p is None else h_p + delta_h
        climb = s.climb_rate_m_s
        if climb is not None and inj.mode == "drift":
            climb = climb + inj.value
    pressure = s.static_pressure_pa
    if new_h is not None:  # an altitude beyond the ISA law: a bad value (NaN), counted
        p = static_pressure_pa(new_h)
        pressure = math.nan if p is None else p
    return dataclasses.replace(s, baro_alt_m=alt, static_pressure_pa=pressure, climb_rate_m_s=climb)


def _ahrs(fault: _Fault, s: AttitudeSample, dt: float):
    inj = fault.injection
    if inj.mode == "loss":
        return None
    if inj.mode == "stuck":
        frozen = fault.frozen.setdefault(f"att:{s.source}", s)
        return dataclasses.replace(frozen, time_s=s.time_s, log_time_s=s.log_time_s)
    roll, pitch, yaw = fault.perturb("a", (s.roll_rad, s.pitch_rad, s.yaw_rad), dt)
    pitch = max(-math.pi / 2, min(math.pi / 2, pitch))
    # an absurd drift (e.g. 1e308 rad/s) overflows to inf: math.remainder raises on
    # it, so it becomes NaN, the bad value the validators count
    roll = math.remainder(roll, 2 * math.pi) if math.isfinite(roll) else math.nan
    return dataclasses.replace(s, roll_rad=roll, pitch_rad=pitch, yaw_rad=yaw % (2 * math.pi))


_HANDLERS = {
    ("imu", ImuSample): _imu,
    ("accel", ImuSample): _accel,
    ("gyro", ImuSample): _gyro,
    ("mag", MagSample): _mag,
    ("gps", GpsSample): _gps,
    ("airspeed", AirDataSample): _airspeed,
    ("baro", AirDataSample): _baro,
    ("ahrs", AttitudeSample): _ahrs,
}
