"""Encode simulated sensor outputs as MAVLink 2 messages (pymavlink, ardupilotmega
dialect) and write them as a ``.tlog``: per frame an 8-byte big-endian timestamp in
microseconds since the Unix epoch, then the raw MAVLink frame.

The simulator hands over plain SI arrays (:class:`TelemetryStream`); all MAVLink
scalings live here, mirroring what ArduPilot and PX4 put on the wire:

* RAW_IMU / SCALED_IMU2: accel mG (specific force / g0 * 1000), gyro mrad/s, mag mGauss
  (ArduPilot's units; ``time_usec`` resp. ``time_boot_ms`` since boot).
* HIGHRES_IMU (PX4): m/s^2, rad/s, gauss, abs/diff pressure hPa, pressure_alt m.
* SCALED_PRESSURE: press_abs and press_diff hPa, temperature cdegC.
* VIBRATION: vibration levels m/s^2 (no clipping is simulated).
* AOA_SSA (ArduPilot dialect): angle of attack and sideslip in degrees.
* GPS_RAW_INT: degE7, mm, cm/s, cdeg; ATTITUDE rad, rad/s; GLOBAL_POSITION_INT degE7,
  mm, cm/s, cdeg; VFR_HUD m/s, deg, %; WIND: direction the wind comes *from*, deg.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, Union

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.physics import G0, wrap_pi



@dataclass
class TelemetryStream:
    """One message type's samples: autopilot time, receive (tlog) time, SI fields."""

    name: str
    t_boot_s: np.ndarray
    log_time_s: np.ndarray
    fields: Dict[str, np.ndarray] = field(default_factory=dict)
    constants: Dict[str, float] = field(default_factory=dict)
    #: sender; None = the vehicle's (write_tlog arguments). A GCS heartbeat uses 255/190.
    system_id: Optional[int] = None
    component_id: Optional[int] = None

    def __len__(self) -> int:
        return len(self.t_boot_s)


def _i16(x) -> int:
    return int(max(-32768, min(32767, round(float(x)))))


def _ms(t) -> int:
    return int(round(float(t) * 1e3)) & 0xFFFFFFFF


def _us(t) -> int:
    return int(round(float(t) * 1e6))


def _deg_e7(rad) -> int:
    return int(round(math.degrees(float(rad)) * 1e7))


def _enc_raw_imu(mav, s, k):
    a, g, m = s.fields["accel"][k], s.fields["gyro"][k], s.fields["mag"][k]
    return mav.raw_imu_encode(_us(s.t_boot_s[k]),
                              *(_i16(v * 1000.0 / G0) for v in a),
                              *(_i16(v * 1000.0) for v in g),
                              *(_i16(v * 1000.0) for v in m),
                              0, _i16(s.fields["temperature_c"][k] * 100))


def _enc_scaled_imu2(mav, s, k):
    a, g, m = s.fields["accel"][k], s.fields["gyro"][k], s.fields["mag"][k]
    return mav.scaled_imu2_encode(_ms(s.t_boot_s[k]),
                                  *(_i16(v * 1000.0 / G0) for v in a),
                                  *(_i16(v * 1000.0) for v in g),
                                  *(_i16(v * 1000.0) for v in m),
                                  _i16(s.fields["temperature_c"][k] * 100))


def _enc_highres_imu(mav, s, k):
    f = s.fields
    a, g, m = f["accel"][k], f["gyro"][k], f["mag"][k]
    return mav.highres_imu_encode(_us(s.t_boot_s[k]), *map(float, a), *map(float, g),
                                  *map(float, m), float(f["static_pressure_pa"][k]) / 100.0,
                                  float(f["diff_pressure_pa"][k]) / 100.0,
                                  float(f["pressure_alt_m"][k]), float(f["temperature_c"][k]),
                                  0x1FFF, 0)


def _enc_scaled_pressure(mav, s, k):
    f = s.fields
    return mav.scaled_pressure_encode(_ms(s.t_boot_s[k]), float(f["static_pressure_pa"][k]) / 100.0,
                                      float(f["diff_pressure_pa"][k]) / 100.0,
                                      _i16(f["temperature_c"][k] * 100), 0)


def _enc_gps_raw_int(mav, s, k):
    f = s.fields
    fix = int(f["fix_type"][k])
    vel = f["vel_ned"][k]
    if fix >= 3:
        gs = int(round(float(f["ground_speed"][k]) * 100))
        cog = int(round(math.degrees(float(f["course_rad"][k])) * 100)) % 36000
        eph = int(round(float(f["hdop"][k]) * 100))
        lat, lon = _deg_e7(f["lat_rad"][k]), _deg_e7(f["lon_rad"][k])
        alt = int(round(float(f["alt_msl_m"][k]) * 1000))
        h_acc = int(round(float(f["h_acc_m"][k]) * 1000))
        v_acc = int(round(float(f["v_acc_m"][k]) * 1000))
        vel_acc = int(round(float(f["speed_acc_m_s"][k]) * 1000))
    else:  # no fix: ArduPilot keeps the last location, but speed/course are unknown
        gs, cog, eph = 0, 0, 9999
        lat, lon = _deg_e7(f["lat_rad"][k]), _deg_e7(f["lon_rad"][k])
        alt = int(round(float(f["alt_msl_m"][k]) * 1000))
        h_acc = v_acc = vel_acc = 0
    del vel
    return mav.gps_raw_int_encode(_us(s.t_boot_s[k]), fix, lat, lon, alt, eph, 65535, gs, cog,
                                  int(f["satellites"][k]), alt, h_acc, v_acc, vel_acc, 0, 0)


def _enc_attitude(mav, s, k):
    f = s.fields
    r = f["rates"][k]
    return mav.attitude_encode(_ms(s.t_boot_s[k]), float(f["roll"][k]), float(f["pitch"][k]),
                               wrap_pi(float(f["yaw"][k])), float(r[0]), float(r[1]), float(r[2]))


def _enc_global_position_int(mav, s, k):
    f = s.fields
    v = f["vel_ned"][k]
    hdg = int(round(math.degrees(float(f["yaw"][k]) % (2 * math.pi)) * 100)) % 36000
    return mav.global_position_int_encode(
        _ms(s.t_boot_s[k]), _deg_e7(f["lat_rad"][k]), _deg_e7(f["lon_rad"][k]),
        int(round(float(f["alt_msl_m"][k]) * 1000)), int(round(float(f["relative_alt_m"][k]) * 1000)),
        _i16(v[0] * 100), _i16(v[1] * 100), _i16(v[2] * 100), hdg)


def _enc_vfr_hud(mav, s, k):
    f = s.fields
    heading = int(round(math.degrees(float(f["yaw"][k]) % (2 * math.pi)))) % 360
    return mav.vfr_hud_encode(float(f["ias_m_s"][k]), float(f["ground_speed"][k]), heading,
                              int(round(float(f["throttle"][k]) * 100)),
                              float(f["alt_msl_m"][k]), float(f["climb_rate_m_s"][k]))


def _enc_wind(mav, s, k):
    w = s.fields["wind_ned"][k]
    direction = math.degrees(math.atan2(-w[1], -w[0])) % 360.0  # where it blows from
    return mav.wind_encode(direction, math.hypot(w[0], w[1]), float(-w[2]))


def _enc_aoa_ssa(mav, s, k):
    f = s.fields
    return mav.aoa_ssa_encode(_us(s.t_boot_s[k]), math.degrees(float(f["aoa_rad"][k])),
                              math.degrees(float(f["sideslip_rad"][k])))


def _enc_vibration(mav, s, k):
    v = s.fields["vibration_m_s2"][k]
    return mav.vibration_encode(_us(s.t_boot_s[k]), float(v[0]), float(v[1]), float(v[2]), 0, 0, 0)


def _enc_heartbeat(mav, s, k):
    c = s.constants
    return mav.heartbeat_encode(int(c["type"]), int(c["autopilot"]), int(c["base_mode"]),
                                int(c["custom_mode"]), int(c["system_status"]), 3)


ENCODERS: Dict[str, Callable] = {
    "RAW_IMU": _enc_raw_imu,
    "SCALED_IMU2": _enc_scaled_imu2,
    "HIGHRES_IMU": _enc_highres_imu,
    "SCALED_PRESSURE": _enc_scaled_pressure,
    "GPS_RAW_INT": _enc_gps_raw_int,
    "ATTITUDE": _enc_attitude,
    "GLOBAL_POSITION_INT": _enc_global_position_int,
    "VFR_HUD": _enc_vfr_hud,
    "WIND": _enc_wind,
    "AOA_SSA": _enc_aoa_ssa,
    "VIBRATION": _enc_vibration,
    "HEARTBEAT": _enc_heartbeat,
}


def write_tlog(path: Union[str, Path], streams: Sequence[TelemetryStream],
               system_id: int = 1, component_id: int = 1) -> Dict[str, int]:
    """Merge the streams by receive time and write them as a MAVLink 2 ``.tlog``.

    Returns the number of frames written per message name. Frames are written in
    non-decreasing timestamp order, as a ground station logging a link would.
    """
    mav = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    order_t, order_s, order_k = [], [], []
    for si, s in enumerate(streams):
        if s.name not in ENCODERS:
            raise ValueError(f"no MAVLink encoder for {s.name}")
        order_t.append(np.asarray(s.log_time_s, dtype=float))
        order_s.append(np.full(len(s), si, dtype=np.int32))
        order_k.append(np.arange(len(s), dtype=np.int64))
    t_all = np.concatenate(order_t) if order_t else np.empty(0)
    s_all = np.concatenate(order_s) if order_s else np.empty(0, dtype=np.int32)
    k_all = np.concatenate(order_k) if order_k else np.empty(0, dtype=np.int64)
    order = np.lexsort((k_all, s_all, t_all))
    counts: Dict[str, int] = {s.name: 0 for s in streams}
    pack_ts = struct.Struct(">Q").pack
    chunks: List[bytes] = []
    # one sequence counter per sender, as each system numbers its own frames
    seqs: Dict[tuple, int] = {}
    for j in order:
        s = streams[s_all[j]]
        sender = (s.system_id if s.system_id is not None else system_id,
                  s.component_id if s.component_id is not None else component_id)
        mav.srcSystem, mav.srcComponent = sender
        mav.seq = seqs.get(sender, 0)
        msg = ENCODERS[s.name](mav, s, int(k_all[j]))
        chunks.append(pack_ts(int(round(t_all[j] * 1e6))) + msg.pack(mav))
        seqs[sender] = (mav.seq + 1) % 256  # pack() does not advance it (send() would)
        counts[s.name] += 1
    Path(path).write_bytes(b"".join(chunks))
    return counts
