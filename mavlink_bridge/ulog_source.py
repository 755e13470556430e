"""PX4 ULog (``.ulg``) input: the same typed samples as MAVLink gives.

Read with pyulog. Topics used: ``sensor_combined`` (gyro rad/s, accelerometer
m/s², magnetometer gauss at its relative timestamp, baro altitude), ``vehicle_attitude``
(quaternion w, x, y, z: the autopilot's attitude, used as the reference like
ATTITUDE), ``vehicle_gps_position`` and ``airspeed`` when present, and
``vehicle_status`` (vehicle type; autopilot = PX4). A ULog has no separate receive
clock, so ``log_time_s`` equals the autopilot time. Samples come out in time order.
"""

from __future__ import annotations

import heapq
import logging
import math
from collections import Counter
from pathlib import Path
from typing import Iterator, List

import numpy as np

from companion.samples import AirDataSample, AttitudeSample, GpsSample, ImuSample, MagSample, Sample, VehicleSample

from .decode import MAV_AUTOPILOT_PX4, euler_from_quaternion

log = logging.getLogger(__name__)
DEG = math.pi / 180.0


class UlogSource:
    """Reads a PX4 ULog file (pyulog) as the same typed samples the MAVLink decoder makes."""

    kind = "ulg"

    def __init__(self, path: Path):
        from pyulog import ULog

        self.path = Path(path)
        self.size_bytes = self.path.stat().st_size
        self.ulog = ULog(str(self.path))
        self.messages_read = 0
        self.read_errors = 0
        self.rejected = Counter()

    def _topic(self, name: str):
        for d in self.ulog.data_list:
            if d.name == name and d.multi_id == 0:
                return d.data
        return None

    def _streams(self) -> List[Iterator[Sample]]:
        streams = []
        sc = self._topic("sensor_combined")
        if sc is not None:
            streams.append(self._imu(sc))
        att = self._topic("vehicle_attitude")
        if att is not None:
            streams.append(self._attitude(att))
        gps = self._topic("vehicle_gps_position")
        if gps is not None:
            streams.append(self._gps(gps))
        status = self._topic("vehicle_status")
        if status is not None:
            streams.append(self._status(status))
        return streams

    def _imu(self, d) -> Iterator[Sample]:
        t = d["timestamp"] * 1e-6
        gyro = np.column_stack([d[f"gyro_rad[{i}]"] for i in range(3)])
        acc = np.column_stack([d[f"accelerometer_m_s2[{i}]"] for i in range(3)])
        has_mag = "magnetometer_ga[0]" in d
        if has_mag:
            mag = np.column_stack([d[f"magnetometer_ga[{i}]"] for i in range(3)])
            mag_rel = d.get("magnetometer_timestamp_relative")
        baro = d.get("baro_alt_meter")
        last_mag = None
        for i in range(len(t)):
            ti = float(t[i])
            if not (np.all(np.isfinite(gyro[i])) and np.all(np.isfinite(acc[i]))):
                self.rejected["sensor_combined: non-finite field"] += 1
                continue
            yield ImuSample(ti, ti, tuple(map(float, acc[i])), tuple(map(float, gyro[i])), 0, "sensor_combined")
            if has_mag and np.all(np.isfinite(mag[i])):
                tm = ti + (float(mag_rel[i]) * 1e-6 if mag_rel is not None and abs(mag_rel[i]) < 1e6 else 0.0)
                value = tuple(map(float, mag[i]))
                if value != last_mag:  # the topic repeats the last reading between updates
                    last_mag = value
                    yield MagSample(max(tm, ti), ti, value, 0, "sensor_combined")
            if baro is not None and i % 5 == 0 and math.isfinite(baro[i]):
                yield AirDataSample(ti, ti, baro_alt_m=float(baro[i]), source="sensor_combined")

    def _attitude(self, d) -> Iterator[Sample]:
        t = d["timestamp"] * 1e-6
        for i in range(len(t)):
            q = [float(d[f"q[{k}]"][i]) for k in range(4)]
            try:
                roll, pitch, yaw = euler_from_quaternion(*q)
            except ValueError:
                self.rejected["vehicle_attitude: degenerate quaternion"] += 1
                continue
            rates = None
            if "rollspeed" in d:
                rates = (float(d["rollspeed"][i]), float(d["pitchspeed"][i]), float(d["yawspeed"][i]))
            yield AttitudeSample(float(t[i]), float(t[i]), roll, pitch, yaw % (2 * math.pi), rates, "ATTITUDE")

    def _gps(self, d) -> Iterator[Sample]:
        t = d["timestamp"] * 1e-6
        for i in range(len(t)):
            ti = float(t[i])
            fix = int(d["fix_type"][i])
            if fix < 3:
                yield GpsSample(ti, ti, fix, source="vehicle_gps_position")
                continue
            vel = (float(d["vel_n_m_s"][i]), float(d["vel_e_m_s"][i]), float(d["vel_d_m_s"][i]))
            yield GpsSample(ti, ti, fix, lat_rad=d["lat"][i] * 1e-7 * DEG, lon_rad=d["lon"][i] * 1e-7 * DEG,
                            alt_msl_m=d["alt"][i] * 1e-3, vel_ned_m_s=vel,
                            ground_speed_m_s=math.hypot(vel[0], vel[1]),
                            course_rad=math.atan2(vel[1], vel[0]) % (2 * math.pi),
                            source="vehicle_gps_position")

    def _status(self, d) -> Iterator[Sample]:
        t = d["timestamp"] * 1e-6
        for i in range(len(t)):
            sysid = int(d["system_id"][i]) if "system_id" in d else 1
            compid = int(d["component_id"][i]) if "component_id" in d else 1
            mav_type = int(d["system_type"][i]) if "system_type" in d else 0
            yield VehicleSample(float(t[i]), float(t[i]), sysid, compid, mav_type, MAV_AUTOPILOT_PX4, 0, 0,
                                "vehicle_status")

    def samples(self) -> Iterator[Sample]:
        """Every sample of the log, merged in time order."""
        for sample in heapq.merge(*self._streams(), key=lambda s: s.time_s):
            self.messages_read += 1
            yield sample

    def close(self) -> None:
        pass
