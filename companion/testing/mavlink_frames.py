"""MAVLink frame builders and the decoded-sample sanity check, for the fuzz tests
(``tests/test_fuzz_*``) and ``benchmarks/fuzz_atheris.py``: wire bytes of a message
as MAVLink 1/2 (optionally signed, or with a wrong length and a valid CRC), and what
is physically wrong with a decoded sample.
"""

from __future__ import annotations

import dataclasses
import math
import struct

from pymavlink.dialects.v10 import ardupilotmega as mav1
from pymavlink.dialects.v20 import ardupilotmega as mav2

from ..samples import (
    AeroAnglesSample, AirDataSample, AttitudeSample, GpsSample, ImuSample, MagSample,
    VehicleSample, WindSample,
)

#: every MAVLink message the decoder maps (mavlink_bridge.decode.Decoder._handlers)
DECODED_TYPES = ("RAW_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3", "HIGHRES_IMU",
                 "GPS_RAW_INT", "GPS2_RAW", "GLOBAL_POSITION_INT", "VFR_HUD", "SCALED_PRESSURE",
                 "SCALED_PRESSURE2", "SCALED_PRESSURE3", "ATTITUDE", "ATTITUDE_QUATERNION",
                 "AHRS2", "WIND", "WIND_COV", "AOA_SSA", "HEARTBEAT")
#: a few the decoder ignores, so the ignore path is fuzzed too
#: (none with char fields: pymavlink turns those into str, which v1 repacking trips on)
IGNORED_TYPES = ("SYS_STATUS", "RC_CHANNELS", "SERVO_OUTPUT_RAW", "BATTERY_STATUS",
                 "NAV_CONTROLLER_OUTPUT")

CLASS_BY_NAME = {cls.msgname: cls for cls in mav2.mavlink_map.values()}

INT_RANGE = {"uint8_t": (0, 2**8 - 1), "int8_t": (-2**7, 2**7 - 1),
             "uint16_t": (0, 2**16 - 1), "int16_t": (-2**15, 2**15 - 1),
             "uint32_t": (0, 2**32 - 1), "int32_t": (-2**31, 2**31 - 1),
             "uint64_t": (0, 2**64 - 1), "int64_t": (-2**63, 2**63 - 1)}
def pack(msg, system_id=1, component_id=1, version=2, sign_key: bytes | None = None, seq=0):
    """Wire bytes of ``msg`` as MAVLink 1 or 2 (optionally signed)."""
    dialect = mav1 if version == 1 else mav2
    link = dialect.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    link.seq = seq % 256
    if sign_key is not None and version == 2:
        link.signing.secret_key = sign_key
        link.signing.sign_outgoing = True
        link.signing.link_id = 1
        link.signing.timestamp = 1
    if version == 1:
        v1_cls = mav1.mavlink_map.get(msg.get_msgId())
        if v1_cls is not None:
            msg = v1_cls(*[getattr(msg, name) for name in v1_cls.fieldnames])
    return msg.pack(link)


def frame_with_length(msg, payload_len: int, version=2, seq=0) -> bytes:
    """A frame whose payload is cut or zero-padded to ``payload_len`` bytes, with a
    *valid* CRC, so only the length is wrong (MAVLink 2 allows cut trailing zeros;
    MAVLink 1 does not)."""
    full = pack(msg, version=version, seq=seq)
    header = 10 if version == 2 else 6
    payload = full[header:header + full[1]]
    payload = (payload + bytes(max(payload_len - len(payload), 0)))[:payload_len]
    if version == 2:
        head = bytes([0xFD, len(payload), 0, 0, seq % 256, 1, 1]) + struct.pack("<I", msg.get_msgId())[:3]
    else:
        head = bytes([0xFE, len(payload), seq % 256, 1, 1, msg.get_msgId() & 0xFF])
    crc = mav2.x25crc(head[1:] + payload)
    crc.accumulate(struct.pack("B", msg.crc_extra))
    return head + payload + struct.pack("<H", crc.crc)


def parse_all(data: bytes):
    """Everything pymavlink makes of ``data`` (robust parsing, as the tlog reader)."""
    link = mav2.MAVLink(None)
    link.robust_parsing = True
    out = []
    for i in range(len(data)):
        msg = link.parse_char(data[i:i + 1])
        if msg is not None:
            out.append(msg)
    return out


# -- what a decoded sample may look like -------------------------------------------

#: sources that carry no autopilot time (time_s NaN until the time base fills it)
UNTIMED = {"VFR_HUD", "AHRS2", "WIND", "HEARTBEAT", "GPS_RAW_INT", "GPS2_RAW"}
EPS = 1e-3
#: field -> (low, high); anything outside is physically impossible for that field
BOUNDS = {
    "specific_force_m_s2": (-50 * 9.80665 - EPS, 50 * 9.80665 + EPS),
    "gyro_rad_s": (-40.0, 40.0), "rates_rad_s": (-40.0, 40.0),
    "field_gauss": (-20.0, 20.0),
    "lat_rad": (-math.pi / 2, math.pi / 2), "lon_rad": (-math.pi, math.pi),
    "alt_msl_m": (-1000.0, 50_000.0), "baro_alt_m": (-1000.0, 50_000.0),
    "vel_ned_m_s": (-400.0, 400.0), "ground_speed_m_s": (0.0, 500.0),
    "course_rad": (0.0, 2 * math.pi), "yaw_rad": (0.0, 2 * math.pi),
    "roll_rad": (-math.pi - EPS, math.pi + EPS), "pitch_rad": (-math.pi / 2 - EPS, math.pi / 2 + EPS),
    "aoa_rad": (-math.pi / 2, math.pi / 2), "sideslip_rad": (-math.pi / 2, math.pi / 2),
    "ias_m_s": (0.0, 400.0), "tas_m_s": (0.0, 400.0),
    "diff_pressure_pa": (-10_000.0, 100_000.0), "static_pressure_pa": (100.0, 120_000.0),
    "climb_rate_m_s": (-200.0, 200.0), "temperature_k": (150.0, 400.0),
    "wind_ned_m_s": (-200.0, 200.0),
    "time_s": (0.0, 2e13),  # uint64 µs of boot time at most ~1.8e13 s
}
#: intervals open at the top: [0, 2π)
HALF_OPEN = {"course_rad", "yaw_rad"}
SAMPLE_TYPES = (ImuSample, MagSample, GpsSample, AirDataSample, AeroAnglesSample, WindSample,
                AttitudeSample, VehicleSample)


def sample_problems(sample) -> list:
    """What is wrong with a decoded sample (empty list: nothing)."""
    problems = []
    if not isinstance(sample, SAMPLE_TYPES):
        return [f"not a sample type: {type(sample).__name__}"]
    for f in dataclasses.fields(sample):
        value = getattr(sample, f.name)
        if value is None or isinstance(value, str) or f.name == "log_time_s":
            continue
        values = value if isinstance(value, tuple) else (value,)
        for v in values:
            if f.name == "time_s" and math.isnan(v) and sample.source in UNTIMED:
                continue
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                problems.append(f"{type(sample).__name__}.{f.name} = {v!r} (not finite)")
                continue
            lo, hi = BOUNDS.get(f.name, (-math.inf, math.inf))
            if v < lo or v > hi or (f.name in HALF_OPEN and v >= hi):
                problems.append(f"{type(sample).__name__}.{f.name} = {v!r} outside [{lo}, {hi}]")
    return problems


