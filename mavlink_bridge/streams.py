"""Which telemetry streams the pipeline asks the autopilot for, and at which rate
(MAV_CMD_SET_MESSAGE_INTERVAL, ArduPilot's REQUEST_DATA_STREAM fallback)."""

from __future__ import annotations

from typing import Optional

from . import dialect

mavlink = dialect.mavlink
MAV_AUTOPILOT_ARDUPILOTMEGA = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA  # 3
MAV_AUTOPILOT_PX4 = mavlink.MAV_AUTOPILOT_PX4  # 12

#: message id -> which rate (imu or other) the pipeline wants it at
IMU_MESSAGES = ("RAW_IMU", "SCALED_IMU", "SCALED_IMU2", "HIGHRES_IMU")
OTHER_MESSAGES = ("ATTITUDE", "ATTITUDE_QUATERNION", "GPS_RAW_INT", "GLOBAL_POSITION_INT",
                  "VFR_HUD", "SCALED_PRESSURE", "SCALED_PRESSURE2")
ARDUPILOT_MESSAGES = ("AHRS2", "WIND", "AOA_SSA")
PX4_MESSAGES = ("WIND_COV",)
#: ArduPilot stream groups covering the messages above (REQUEST_DATA_STREAM fallback)
ARDUPILOT_STREAMS = {
    mavlink.MAV_DATA_STREAM_RAW_SENSORS: "imu",  # RAW_IMU, SCALED_IMU2, SCALED_PRESSURE
    mavlink.MAV_DATA_STREAM_EXTRA1: "other",  # ATTITUDE
    mavlink.MAV_DATA_STREAM_EXTRA2: "other",  # VFR_HUD
    mavlink.MAV_DATA_STREAM_EXTRA3: "other",  # AHRS2, WIND
    mavlink.MAV_DATA_STREAM_POSITION: "other",  # GLOBAL_POSITION_INT
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: "other",  # GPS_RAW_INT
}


def stream_requests(autopilot: Optional[int], imu_rate_hz: float, other_rate_hz: float):
    """[(name, message id, interval µs)] the pipeline asks for: one list for every
    source (pymavlink and MAVSDK send the same MAV_CMD_SET_MESSAGE_INTERVAL set)."""
    names = list(IMU_MESSAGES) + list(OTHER_MESSAGES)
    if autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        names += ARDUPILOT_MESSAGES
    elif autopilot == MAV_AUTOPILOT_PX4:
        names += PX4_MESSAGES
    out = []
    for name in names:
        rate = imu_rate_hz if name in IMU_MESSAGES else other_rate_hz
        out.append((name, getattr(mavlink, f"MAVLINK_MSG_ID_{name}"), int(round(1e6 / rate))))
    return out


def data_stream_requests(imu_rate_hz: float, other_rate_hz: float):
    """[(MAV_DATA_STREAM id, rate Hz)] of ArduPilot's REQUEST_DATA_STREAM fallback."""
    return [(stream_id, max(1, int(round(imu_rate_hz if kind == "imu" else other_rate_hz))))
            for stream_id, kind in ARDUPILOT_STREAMS.items()]
