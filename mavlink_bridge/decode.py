"""MAVLink (and DataFlash) messages -> typed samples, in SI units.

Only this module knows MAVLink scalings. Units per message, as ArduPilot and PX4
actually send them (common.xml, ArduPilot GCS_Common.cpp, PX4 mavlink streams):

* RAW_IMU — common.xml says "raw", but ArduPilot fills it with scaled values:
  accel mG, gyro mrad/s, mag mGauss. PX4 does not send it; from PX4 (or any
  autopilot not known to scale it) it is ignored and counted.
* SCALED_IMU / SCALED_IMU2 / SCALED_IMU3 — mG, mrad/s, mGauss; ``time_boot_ms``.
* HIGHRES_IMU (PX4) — m/s², rad/s, gauss, hPa, °C; ``time_usec``; ``id`` = instance.
* GPS_RAW_INT / GPS2_RAW — degE7, mm, cm/s, cdeg; ``time_usec`` is boot time unless
  it looks like UNIX time (then the sample is timed by the time base at its arrival,
  and says so: ``GpsSample.time_from_arrival``).
* GLOBAL_POSITION_INT — the autopilot's navigation solution: degE7, mm, cm/s NED.
* VFR_HUD — airspeed and groundspeed m/s, alt m, climb m/s; untimed.
* SCALED_PRESSURE/2/3 — press_abs and press_diff in hPa, temperature c°C.
* ATTITUDE rad; ATTITUDE_QUATERNION (w, x, y, z); AHRS2 rad (untimed).
* WIND (ArduPilot) — direction the wind comes *from* in degrees, speed m/s,
  speed_z m/s (down); WIND_COV (PX4) — wind_x north, wind_y east, m/s.
* AOA_SSA (ArduPilot) — degrees.
* HEARTBEAT — only from autopilots (``autopilot`` != MAV_AUTOPILOT_INVALID).

Every decoded sample carries the raw autopilot time in ``time_s`` (NaN when the
message has none); :mod:`companion.timebase` fills and orders it. Bad values
(NaN/inf, out of physical range) drop the sample and are counted by reason.
"""

from __future__ import annotations

import logging
import math
from collections import Counter, deque
from typing import Callable, Dict, List, Optional

from companion.physics import G0
from companion.samples import (
    AeroAnglesSample,
    AirDataSample,
    AttitudeSample,
    NAV_SOLUTION_INSTANCE,
    GpsSample,
    ImuSample,
    MagSample,
    Sample,
    VehicleSample,
    WindSample,
)

log = logging.getLogger(__name__)

NAN = float("nan")
DEG = math.pi / 180.0
TWO_PI = 2.0 * math.pi
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_AUTOPILOT_INVALID = 8
MAV_TYPE_GCS = 6
#: time_usec above this is UNIX time, not time since boot (~31 years in µs)
UNIX_TIME_USEC = 1e15

# Physical plausibility limits (anything beyond is a corrupt or impossible value).
MAX_SPECIFIC_FORCE_M_S2 = 50.0 * G0
MAX_RATE_RAD_S = 40.0
MAX_FIELD_GAUSS = 20.0
MAX_SPEED_M_S = 400.0
MAX_ALT_M = 50_000.0
MIN_ALT_M = -1_000.0
MAX_WIND_Z_M_S = 50.0
#: a frame identical to one of the last DUPLICATE_DEPTH of its type (same ids,
#: sequence number, payload and CRC) received within this long is the same frame
#: again: a ground station logging the vehicle over two links writes each twice
DUPLICATE_WINDOW_S = 0.5
DUPLICATE_DEPTH = 4


#: instance of each numbered message (a table, not a dict literal per message)
_SCALED_IMU_INSTANCE = {"SCALED_IMU": 0, "SCALED_IMU2": 1, "SCALED_IMU3": 2}
_SCALED_PRESSURE_INSTANCE = {"SCALED_PRESSURE": 0, "SCALED_PRESSURE2": 1, "SCALED_PRESSURE3": 2}


class DecodeStats:
    """Counters of what the decoder saw and rejected (go into summary.json)."""

    def __init__(self) -> None:
        self.messages = 0
        self.decoded = Counter()  # message type -> samples produced
        self.ignored = Counter()  # message type -> not used
        self.rejected = Counter()  # "TYPE: reason" -> count
        self.skipped = Counter()  # message type -> nothing to say (no fix yet, a GCS heartbeat)
        self.used = 0  # messages that produced at least one sample
        self.bad_frames = 0
        self.duplicate_frames = 0  # the same frame again (a GCS recording two links)

    def to_dict(self) -> dict:
        return {"messages": self.messages, "bad_frames": self.bad_frames,
                "decoded": dict(sorted(self.decoded.items())),
                "rejected": dict(sorted(self.rejected.items())),
                "skipped": dict(sorted(self.skipped.items())), "used": self.used,
                "ignored_types": len(self.ignored), "duplicate_frames": self.duplicate_frames}


class RejectedValue(ValueError):
    """A decoded field outside its physical range or not finite (counted, never fatal)."""


def _finite(*values) -> None:
    for v in values:
        if not math.isfinite(v):
            raise RejectedValue("non-finite field")


def _within(value: float, low: float, high: float, what: str) -> float:
    if not math.isfinite(value):
        raise RejectedValue(f"non-finite {what}")
    if value < low or value > high:
        raise RejectedValue(f"{what} out of range ({value:g})")
    return value


def _vec(x: float, y: float, z: float, scale: float, limit: float, what: str):
    out = (x * scale, y * scale, z * scale)
    if -limit <= out[0] <= limit and -limit <= out[1] <= limit and -limit <= out[2] <= limit:
        return out  # (NaN fails every comparison: it takes the checks below)
    for v in out:
        _within(v, -limit, limit, what)
    return out


def _wrap_2pi(angle: float) -> float:
    wrapped = angle % TWO_PI
    # (-1e-30) % 2π rounds to exactly 2π: keep the documented [0, 2π)
    return 0.0 if wrapped >= TWO_PI else wrapped


def euler_from_quaternion(w: float, x: float, y: float, z: float):
    """ZYX Euler angles from a unit quaternion (Kosacki & Tomczyk eq. 5)."""
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if not math.isfinite(norm) or norm < 1e-6:
        raise RejectedValue("degenerate quaternion")
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    roll = math.atan2(2.0 * (w * x + y * z), w * w - x * x - y * y + z * z)
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)
    return roll, pitch, yaw


def _instance_field(msg) -> int:
    """The ``id`` (IMU instance) extension field of RAW_IMU/HIGHRES_IMU.

    Not ``getattr(msg, "id")``: message classes also have a class attribute ``id``
    (the message id, 27 for RAW_IMU) that shows through when a dialect or a MAVLink 1
    frame lacks the extension field.
    """
    return int(vars(msg).get("id", 0) or 0)


class Decoder:
    """Stateless per message except for what HEARTBEAT tells about the autopilot."""

    def __init__(self) -> None:
        self.stats = DecodeStats()
        self.autopilot: Optional[int] = None  # MAV_AUTOPILOT of the vehicle
        self.system_id: Optional[int] = None
        #: message type -> its last frames' bytes and receive times (duplicates)
        self._recent_frames: Dict[str, deque] = {}
        self._handlers: Dict[str, Callable] = {
            "RAW_IMU": self._raw_imu,
            "SCALED_IMU": self._scaled_imu,
            "SCALED_IMU2": self._scaled_imu,
            "SCALED_IMU3": self._scaled_imu,
            "HIGHRES_IMU": self._highres_imu,
            "GPS_RAW_INT": self._gps_raw,
            "GPS2_RAW": self._gps_raw,
            "GLOBAL_POSITION_INT": self._global_position,
            "VFR_HUD": self._vfr_hud,
            "SCALED_PRESSURE": self._scaled_pressure,
            "SCALED_PRESSURE2": self._scaled_pressure,
            "SCALED_PRESSURE3": self._scaled_pressure,
            "ATTITUDE": self._attitude,
            "ATTITUDE_QUATERNION": self._attitude_quaternion,
            "AHRS2": self._ahrs2,
            "WIND": self._wind,
            "WIND_COV": self._wind_cov,
            "AOA_SSA": self._aoa_ssa,
            "HEARTBEAT": self._heartbeat,
            # ArduPilot DataFlash (.bin) messages
            "IMU": self._df_imu,
            "IMU2": self._df_imu,
            "IMU3": self._df_imu,
            "GPS": self._df_gps,
            "GPS2": self._df_gps,
            "ARSP": self._df_arsp,
            "ASP2": self._df_arsp,
            "BARO": self._df_baro,
            "BAR2": self._df_baro,
            "MAG": self._df_mag,
            "MAG2": self._df_mag,
            "ATT": self._df_att,
        }

    @property
    def message_types(self) -> frozenset:
        """The message types this decoder reads (any other is counted as ignored)."""
        return frozenset(self._handlers)

    # -- entry point ---------------------------------------------------------
    def decode(self, msg, log_time_s: float) -> List[Sample]:
        """Samples from one message; [] for unknown, bad or rejected ones."""
        self.stats.messages += 1
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.stats.bad_frames += 1
            return []
        handler = self._handlers.get(mtype)
        if handler is None:
            self.stats.ignored[mtype] += 1
            return []
        buf = getattr(msg, "_msgbuf", None)  # MAVLink only (a DataFlash record has none)
        if buf is not None and self._repeated(mtype, buf, log_time_s):
            self.stats.duplicate_frames += 1
            return []
        try:
            out = handler(msg, mtype, log_time_s)
        except RejectedValue as exc:
            self._reject(mtype, str(exc))
            return []
        except (AttributeError, TypeError, ValueError, OverflowError) as exc:
            # A frame that decoded but whose fields make no sense (wrong length
            # padded with zeros, a DataFlash format we do not know, …).
            self._reject(mtype, f"undecodable ({type(exc).__name__})")
            return []
        stats = self.stats
        if out is None:
            stats.skipped[mtype] += 1
            return []
        if out.__class__ is not list:
            out = [out]
        stats.used += 1
        stats.decoded[mtype] += len(out)
        return out

    def _repeated(self, mtype: str, buf, log_time_s: float) -> bool:
        """``buf`` is a frame of ``mtype`` seen moments ago. The time stamp of an
        untimed message (VFR_HUD, AHRS2, WIND) comes from its receive time, so only
        here, where the sequence number is known, can its copy be told from a new
        message (issue 13/14: a duplicated VFR_HUD looked like a stuck baro)."""
        recent = self._recent_frames.get(mtype)
        if recent is None:
            recent = self._recent_frames[mtype] = deque(maxlen=DUPLICATE_DEPTH)
        for old, t in recent:
            if old == buf and abs(log_time_s - t) <= DUPLICATE_WINDOW_S:
                return True
        recent.append((bytes(buf), log_time_s))
        return False

    def _reject(self, mtype: str, reason: str) -> None:
        key = f"{mtype}: {reason}"
        count = self.stats.rejected[key] = self.stats.rejected[key] + 1
        if count == 1:
            log.warning("rejected %s (further ones counted in summary)", key)

    # -- IMU -----------------------------------------------------------------
    def _imu_from_milli(self, msg, time_s, log_time_s, instance, source):
        accel = _vec(msg.xacc, msg.yacc, msg.zacc, 1e-3 * G0, MAX_SPECIFIC_FORCE_M_S2, "accel")
        gyro = _vec(msg.xgyro, msg.ygyro, msg.zgyro, 1e-3, MAX_RATE_RAD_S, "gyro")
        out = [ImuSample(time_s, log_time_s, accel, gyro, instance, source)]
        if msg.xmag or msg.ymag or msg.zmag:  # all-zero: no magnetometer on this IMU
            field = _vec(msg.xmag, msg.ymag, msg.zmag, 1e-3, MAX_FIELD_GAUSS, "mag")
            out.append(MagSample(time_s, log_time_s, field, instance, source))
        return out

    def _raw_imu(self, msg, mtype, log_time_s):
        if self.autopilot is not None and self.autopilot != MAV_AUTOPILOT_ARDUPILOTMEGA:
            raise RejectedValue("unscaled RAW_IMU from a non-ArduPilot autopilot")
        instance = _instance_field(msg)
        return self._imu_from_milli(msg, msg.time_usec * 1e-6, log_time_s, instance, mtype)

    def _scaled_imu(self, msg, mtype, log_time_s):
        instance = _SCALED_IMU_INSTANCE[mtype]
        return self._imu_from_milli(msg, msg.time_boot_ms * 1e-3, log_time_s, instance, mtype)

    def _highres_imu(self, msg, mtype, log_time_s):
        time_s = msg.time_usec * 1e-6
        instance = _instance_field(msg)
        accel = _vec(msg.xacc, msg.yacc, msg.zacc, 1.0, MAX_SPECIFIC_FORCE_M_S2, "accel")
        gyro = _vec(msg.xgyro, msg.ygyro, msg.zgyro, 1.0, MAX_RATE_RAD_S, "gyro")
        out: List[Sample] = [ImuSample(time_s, log_time_s, accel, gyro, instance, mtype)]
        updated = getattr(msg, "fields_updated", 0xFFFF)
        if updated & 0x1C0 and all(math.isfinite(v) for v in (msg.xmag, msg.ymag, msg.zmag)):
            field = _vec(msg.xmag, msg.ymag, msg.zmag, 1.0, MAX_FIELD_GAUSS, "mag")
            out.append(MagSample(time_s, log_time_s, field, instance, mtype))
        air = {}
        if updated & 0x200 and math.isfinite(msg.abs_pressure):
            air["static_pressure_pa"] = _within(msg.abs_pressure * 100.0, 100.0, 120_000.0, "pressure")
        if updated & 0x400 and math.isfinite(msg.diff_pressure):
            air["diff_pressure_pa"] = _within(msg.diff_pressure * 100.0, -10_000.0, 100_000.0, "diff pressure")
        if updated & 0x800 and math.isfinite(msg.pressure_alt):
            air["baro_alt_m"] = _within(msg.pressure_alt, MIN_ALT_M, MAX_ALT_M, "pressure alt")
        if updated & 0x1000 and math.isfinite(msg.temperature):
            air["temperature_k"] = _within(msg.temperature + 273.15, 150.0, 400.0, "temperature")
        if air:
            out.append(AirDataSample(time_s, log_time_s, instance=instance, source=mtype, **air))
        return out

    # -- GNSS ----------------------------------------------------------------
    def _gps_raw(self, msg, mtype, log_time_s):
        arrival = not msg.time_usec < UNIX_TIME_USEC
        time_s = NAN if arrival else msg.time_usec * 1e-6
        instance = 1 if mtype == "GPS2_RAW" else 0
        fix = int(msg.fix_type)
        if fix < 2 or (msg.lat == 0 and msg.lon == 0):
            return GpsSample(time_s, log_time_s, fix, instance=instance, source=mtype,
                             satellites=msg.satellites_visible, time_from_arrival=arrival)
        lat = _within(msg.lat * 1e-7, -90.0, 90.0, "latitude") * DEG
        lon = _within(msg.lon * 1e-7, -180.0, 180.0, "longitude") * DEG
        alt = _within(msg.alt * 1e-3, MIN_ALT_M, MAX_ALT_M, "altitude")
        speed = course = None
        if msg.vel != 65535:
            speed = _within(msg.vel * 1e-2, 0.0, MAX_SPEED_M_S, "ground speed")
        if msg.cog != 65535:
            course = _wrap_2pi(msg.cog * 1e-2 * DEG)
        h_acc = getattr(msg, "h_acc", 0) or 0
        v_acc = getattr(msg, "v_acc", 0) or 0
        vel_acc = getattr(msg, "vel_acc", 0) or 0
        return GpsSample(
            time_s, log_time_s, fix, lat_rad=lat, lon_rad=lon, alt_msl_m=alt,
            ground_speed_m_s=speed, course_rad=course,
            h_acc_m=h_acc * 1e-3 if h_acc else None, v_acc_m=v_acc * 1e-3 if v_acc else None,
            speed_acc_m_s=vel_acc * 1e-3 if vel_acc else None,
            satellites=None if msg.satellites_visible == 255 else msg.satellites_visible,
            instance=instance, source=mtype, time_from_arrival=arrival)

    def _global_position(self, msg, mtype, log_time_s):
        if msg.lat == 0 and msg.lon == 0:
            return None  # no position yet: nothing to say
        lat = _within(msg.lat * 1e-7, -90.0, 90.0, "latitude") * DEG
        lon = _within(msg.lon * 1e-7, -180.0, 180.0, "longitude") * DEG
        alt = _within(msg.alt * 1e-3, MIN_ALT_M, MAX_ALT_M, "altitude")
        vel = (msg.vx * 1e-2, msg.vy * 1e-2, msg.vz * 1e-2)
        speed = math.hypot(vel[0], vel[1])
        course = _wrap_2pi(math.atan2(vel[1], vel[0]))
        return GpsSample(msg.time_boot_ms * 1e-3, log_time_s, 3, lat_rad=lat, lon_rad=lon,
                         alt_msl_m=alt, vel_ned_m_s=vel, ground_speed_m_s=speed,
                         course_rad=course, instance=NAV_SOLUTION_INSTANCE, source=mtype)

    # -- air data ------------------------------------------------------------
    def _vfr_hud(self, msg, mtype, log_time_s):
        ias = _within(msg.airspeed, -5.0, MAX_SPEED_M_S, "airspeed")
        alt = _within(msg.alt, MIN_ALT_M, MAX_ALT_M, "altitude")
        climb = _within(msg.climb, -200.0, 200.0, "climb rate")
        return AirDataSample(NAN, log_time_s, ias_m_s=max(ias, 0.0), baro_alt_m=alt,
                             climb_rate_m_s=climb, source=mtype)

    def _scaled_pressure(self, msg, mtype, log_time_s):
        instance = _SCALED_PRESSURE_INSTANCE[mtype]
        static = _within(msg.press_abs * 100.0, 100.0, 120_000.0, "static pressure")
        diff = _within(msg.press_diff * 100.0, -10_000.0, 100_000.0, "diff pressure")
        temp = _within(msg.temperature * 0.01 + 273.15, 150.0, 400.0, "temperature")
        return AirDataSample(msg.time_boot_ms * 1e-3, log_time_s, diff_pressure_pa=diff,
                             static_pressure_pa=static, temperature_k=temp,
                             instance=instance, source=mtype)

    # -- attitude ------------------------------------------------------------
    def _attitude(self, msg, mtype, log_time_s):
        _finite(msg.roll, msg.pitch, msg.yaw, msg.rollspeed, msg.pitchspeed, msg.yawspeed)
        roll = _within(msg.roll, -math.pi - 1e-3, math.pi + 1e-3, "roll")
        pitch = _within(msg.pitch, -math.pi / 2 - 1e-3, math.pi / 2 + 1e-3, "pitch")
        yaw = _within(msg.yaw, -TWO_PI, TWO_PI, "yaw")
        rates = _vec(msg.rollspeed, msg.pitchspeed, msg.yawspeed, 1.0, MAX_RATE_RAD_S, "rates")
        return AttitudeSample(msg.time_boot_ms * 1e-3, log_time_s, roll, pitch, _wrap_2pi(yaw),
                              rates, mtype)

    def _attitude_quaternion(self, msg, mtype, log_time_s):
        _finite(msg.q1, msg.q2, msg.q3, msg.q4)
        roll, pitch, yaw = euler_from_quaternion(msg.q1, msg.q2, msg.q3, msg.q4)
        rates = _vec(msg.rollspeed, msg.pitchspeed, msg.yawspeed, 1.0, MAX_RATE_RAD_S, "rates")
        return AttitudeSample(msg.time_boot_ms * 1e-3, log_time_s, roll, pitch, _wrap_2pi(yaw),
                              rates, mtype)

    def _ahrs2(self, msg, mtype, log_time_s):
        _finite(msg.roll, msg.pitch, msg.yaw)
        roll = _within(msg.roll, -math.pi - 1e-3, math.pi + 1e-3, "roll")
        pitch = _within(msg.pitch, -math.pi / 2 - 1e-3, math.pi / 2 + 1e-3, "pitch")
        yaw = _within(msg.yaw, -TWO_PI, TWO_PI, "yaw")
        return AttitudeSample(NAN, log_time_s, roll, pitch, _wrap_2pi(yaw), None, mtype)

    # -- wind, aero angles ---------------------------------------------------
    def _wind(self, msg, mtype, log_time_s):
        _finite(msg.direction, msg.speed, msg.speed_z)
        speed = _within(msg.speed, 0.0, 150.0, "wind speed")
        speed_z = _within(msg.speed_z, -MAX_WIND_Z_M_S, MAX_WIND_Z_M_S, "vertical wind")
        towards = msg.direction * DEG + math.pi  # "direction" is where it blows from
        return WindSample(NAN, log_time_s, (speed * math.cos(towards), speed * math.sin(towards),
                                            speed_z), mtype)

    def _wind_cov(self, msg, mtype, log_time_s):
        _finite(msg.wind_x, msg.wind_y)
        vz = msg.wind_z if math.isfinite(msg.wind_z) else 0.0
        wind = _vec(msg.wind_x, msg.wind_y, vz, 1.0, 150.0, "wind")
        return WindSample(msg.time_usec * 1e-6, log_time_s, wind, mtype)

    def _aoa_ssa(self, msg, mtype, log_time_s):
        aoa = _within(msg.AOA, -90.0, 90.0, "angle of attack") * DEG
        ssa = _within(msg.SSA, -90.0, 90.0, "sideslip") * DEG
        return AeroAnglesSample(msg.time_usec * 1e-6, log_time_s, aoa, ssa, mtype)

    # -- heartbeat -----------------------------------------------------------
    def _heartbeat(self, msg, mtype, log_time_s):
        if msg.autopilot == MAV_AUTOPILOT_INVALID or msg.type == MAV_TYPE_GCS:
            return None  # ground stations, companions, gimbals: not the vehicle
        self.autopilot = msg.autopilot
        self.system_id = msg.get_srcSystem()
        return VehicleSample(NAN, log_time_s, msg.get_srcSystem(), msg.get_srcComponent(),
                             msg.type, msg.autopilot, msg.base_mode, msg.system_status)

    # -- ArduPilot DataFlash (.bin): already in SI/degrees after DFReader scaling --
    @staticmethod
    def _df_instance(msg, mtype) -> int:
        instance = getattr(msg, "I", None)
        if instance is not None:
            return int(instance)
        return int(mtype[-1]) - 1 if mtype[-1].isdigit() else 0

    def _df_imu(self, msg, mtype, log_time_s):
        time_s = msg.TimeUS * 1e-6
        accel = _vec(msg.AccX, msg.AccY, msg.AccZ, 1.0, MAX_SPECIFIC_FORCE_M_S2, "accel")
        gyro = _vec(msg.GyrX, msg.GyrY, msg.GyrZ, 1.0, MAX_RATE_RAD_S, "gyro")
        return ImuSample(time_s, log_time_s, accel, gyro, self._df_instance(msg, mtype), mtype)

    def _df_gps(self, msg, mtype, log_time_s):
        time_s = msg.TimeUS * 1e-6
        instance = self._df_instance(msg, mtype)
        fix = int(msg.Status)
        if fix < 2:
            return GpsSample(time_s, log_time_s, fix, instance=instance, source=mtype)
        lat = _within(msg.Lat, -90.0, 90.0, "latitude") * DEG
        lon = _within(msg.Lng, -180.0, 180.0, "longitude") * DEG
        speed = _within(msg.Spd, 0.0, MAX_SPEED_M_S, "ground speed")
        # a float field: NaN rejects the record (counted), as every other field does
        course = _wrap_2pi(_within(msg.GCrs, -1e4, 1e4, "course") * DEG)
        vz = getattr(msg, "VZ", None)
        vel = None
        if vz is not None and math.isfinite(vz):
            vz = _within(float(vz), -MAX_SPEED_M_S, MAX_SPEED_M_S, "vertical speed")
            vel = (speed * math.cos(course), speed * math.sin(course), vz)
        return GpsSample(time_s, log_time_s, fix, lat_rad=lat, lon_rad=lon,
                         alt_msl_m=_within(msg.Alt, MIN_ALT_M, MAX_ALT_M, "altitude"),
                         vel_ned_m_s=vel, ground_speed_m_s=speed, course_rad=course,
                         satellites=int(getattr(msg, "NSats", 0)), instance=instance,
                         source=mtype)

    def _df_arsp(self, msg, mtype, log_time_s):
        ias = _within(msg.Airspeed, -5.0, MAX_SPEED_M_S, "airspeed")
        diff = _within(msg.DiffPress, -10_000.0, 100_000.0, "diff pressure")
        temp = getattr(msg, "Temp", None)
        temp_k = _within(temp + 273.15, 150.0, 400.0, "temperature") if temp is not None else None
        return AirDataSample(msg.TimeUS * 1e-6, log_time_s, ias_m_s=max(ias, 0.0),
                             diff_pressure_pa=diff, temperature_k=temp_k,
                             instance=self._df_instance(msg, mtype), source=mtype)

    def _df_baro(self, msg, mtype, log_time_s):
        crt = getattr(msg, "CRt", None)
        return AirDataSample(
            msg.TimeUS * 1e-6, log_time_s,
            static_pressure_pa=_within(msg.Press, 100.0, 120_000.0, "static pressure"),
            baro_alt_m=_within(msg.Alt, MIN_ALT_M, MAX_ALT_M, "altitude"),
            climb_rate_m_s=_within(crt, -200.0, 200.0, "climb rate") if crt is not None else None,
            temperature_k=_within(msg.Temp + 273.15, 150.0, 400.0, "temperature"),
            instance=self._df_instance(msg, mtype), source=mtype)

    def _df_mag(self, msg, mtype, log_time_s):
        field = _vec(msg.MagX, msg.MagY, msg.MagZ, 1e-3, MAX_FIELD_GAUSS, "mag")
        return MagSample(msg.TimeUS * 1e-6, log_time_s, field, self._df_instance(msg, mtype), mtype)

    def _df_att(self, msg, mtype, log_time_s):
        roll = _within(msg.Roll, -180.0, 180.0, "roll") * DEG
        pitch = _within(msg.Pitch, -90.0, 90.0, "pitch") * DEG
        yaw = _wrap_2pi(_within(msg.Yaw, -360.0, 720.0, "yaw") * DEG)
        return AttitudeSample(msg.TimeUS * 1e-6, log_time_s, roll, pitch, yaw, None, mtype)
