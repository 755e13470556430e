"""Typed, timestamped sensor samples: the only input the estimation core sees.

Conventions (every module relies on them):

* SI units, angles in radians, units and frames spelled in field names.
* Body frame is FRD (x forward, y right, z down); the navigation frame is NED.
* ``time_s`` is seconds of the autopilot's clock (``time_boot_ms``/``time_usec``),
  made monotonic across autopilot reboots by :mod:`companion.timebase`.
* ``log_time_s`` is the receive time kept alongside (the tlog timestamp, or the
  companion's monotonic clock when live), in seconds.
* Specific force is what an accelerometer reads: about ``(0, 0, -9.81)`` m/s² when
  level and at rest.
* A field that the source message does not carry is ``None``; never a made-up 0.
* Injected partial loss (``--inject accel:loss``) arrives as NaN components of an
  otherwise valid sample: consumers must treat non-finite values as "missing".

Samples are frozen dataclasses so they can be shared, logged and replayed safely.
MAVLink scalings (cdeg, mm/s, degE7, mG …) are converted in ``mavlink_bridge`` only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Tuple, Union

Vector3 = Tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One inertial measurement: accelerometer and gyro, body FRD."""

    time_s: float
    log_time_s: float
    specific_force_m_s2: Vector3
    gyro_rad_s: Vector3
    instance: int = 0
    source: str = ""


@dataclass(frozen=True, slots=True)
class MagSample:
    """Magnetometer field, body FRD, gauss."""

    time_s: float
    log_time_s: float
    field_gauss: Vector3
    instance: int = 0
    source: str = ""


#: ``GpsSample.instance`` of the autopilot's own navigation solution (GLOBAL_POSITION_INT)
NAV_SOLUTION_INSTANCE = 100
#: ``AttitudeSample.source`` of the autopilot's primary attitude (AHRS2/AHRS3 are others)
PRIMARY_AHRS_SOURCES = ("ATTITUDE", "ATTITUDE_QUATERNION", "ATT")


@dataclass(frozen=True, slots=True)
class GpsSample:
    """GNSS fix. ``course_rad`` is the track over ground in [0, 2π).

    ``vel_ned_m_s`` only when the source carries all three components (GPS_RAW_INT
    does not: it has ground speed and course; GLOBAL_POSITION_INT does). Instance
    100 is the autopilot's own navigation solution (GLOBAL_POSITION_INT), not a
    receiver. ``time_from_arrival``: the message carried no usable autopilot time
    (GPS_RAW_INT with UNIX ``time_usec``), so the time base times the fix at its
    arrival — later than the fix's instant by the receiver's, autopilot's and link's
    latency (``[ekf] gnss_arrival_delay_s``).
    """

    time_s: float
    log_time_s: float
    fix_type: int
    lat_rad: Optional[float] = None
    lon_rad: Optional[float] = None
    alt_msl_m: Optional[float] = None
    vel_ned_m_s: Optional[Vector3] = None
    ground_speed_m_s: Optional[float] = None
    course_rad: Optional[float] = None
    h_acc_m: Optional[float] = None
    v_acc_m: Optional[float] = None
    speed_acc_m_s: Optional[float] = None
    satellites: Optional[int] = None
    instance: int = 0
    source: str = ""
    time_from_arrival: bool = False

    @property
    def has_fix(self) -> bool:
        """A 3-D fix or better (MAVLink GPS_FIX_TYPE >= 3)."""
        return self.fix_type >= 3

    @property
    def vel_ne_m_s(self) -> Optional[Tuple[float, float]]:
        """Horizontal ground velocity (north, east): from ``vel_ned_m_s`` when the
        receiver sends it, else from ground speed and course (GPS_RAW_INT)."""
        if self.vel_ned_m_s is not None:
            return self.vel_ned_m_s[0], self.vel_ned_m_s[1]
        if self.ground_speed_m_s is None or self.course_rad is None:
            return None
        return (self.ground_speed_m_s * math.cos(self.course_rad),
                self.ground_speed_m_s * math.sin(self.course_rad))


@dataclass(frozen=True, slots=True)
class AirDataSample:
    """Air data. Different messages fill different fields; the rest stay ``None``."""

    time_s: float
    log_time_s: float
    ias_m_s: Optional[float] = None
    tas_m_s: Optional[float] = None
    diff_pressure_pa: Optional[float] = None
    static_pressure_pa: Optional[float] = None
    baro_alt_m: Optional[float] = None
    climb_rate_m_s: Optional[float] = None
    temperature_k: Optional[float] = None
    instance: int = 0
    source: str = ""


@dataclass(frozen=True, slots=True)
class AeroAnglesSample:
    """Angle of attack and sideslip where the autopilot sends them (AOA_SSA)."""

    time_s: float
    log_time_s: float
    aoa_rad: Optional[float] = None
    sideslip_rad: Optional[float] = None
    source: str = ""


@dataclass(frozen=True, slots=True)
class WindSample:
    """The autopilot's own wind estimate: the velocity the air moves *towards*, NED."""

    time_s: float
    log_time_s: float
    wind_ned_m_s: Vector3
    source: str = ""


@dataclass(frozen=True, slots=True)
class AttitudeSample:
    """The autopilot's attitude (the "hardware AHRS" the service checks and backs up).

    ``yaw_rad`` is in [0, 2π); ``source`` names the message (ATTITUDE, AHRS2, …).
    """

    time_s: float
    log_time_s: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    rates_rad_s: Optional[Vector3] = None
    source: str = ""


@dataclass(frozen=True, slots=True)
class VehicleSample:
    """What a HEARTBEAT tells: vehicle type, autopilot family and state."""

    time_s: float
    log_time_s: float
    system_id: int
    component_id: int
    mav_type: int
    autopilot: int
    base_mode: int
    system_status: int
    source: str = "HEARTBEAT"


Sample = Union[
    ImuSample,
    MagSample,
    GpsSample,
    AirDataSample,
    AeroAnglesSample,
    WindSample,
    AttitudeSample,
    VehicleSample,
]

#: Stream names used for health, injection and time alignment.
STREAM_OF_TYPE = {
    ImuSample: "imu",
    MagSample: "mag",
    GpsSample: "gps",
    AirDataSample: "airdata",
    AeroAnglesSample: "aero",
    WindSample: "wind",
    AttitudeSample: "ahrs",
    VehicleSample: "vehicle",
}


def stream_key(sample: Sample) -> str:
    """A key that identifies one stream: type, message and instance."""
    kind = STREAM_OF_TYPE[type(sample)]
    instance = getattr(sample, "instance", 0)
    return f"{kind}:{sample.source}:{instance}"
