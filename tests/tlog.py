"""Write small MAVLink 2 .tlog files for tests: 8-byte big-endian µs stamp + frame."""

import math
import random
import struct

from pymavlink.dialects.v20 import ardupilotmega as mav2


class TlogWriter:
    def __init__(self, path, system_id=1, component_id=1):
        self.path = path
        self.mav = mav2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.chunks = []

    def add(self, log_time_s, msg):
        self.chunks.append(struct.pack(">Q", int(log_time_s * 1e6)) + msg.pack(self.mav))

    def add_bytes(self, data):
        self.chunks.append(data)

    def save(self):
        self.path.write_bytes(b"".join(self.chunks))
        return self.path


def level_flight(path, seconds=20.0, imu_hz=20, t0_boot=10.0, log0=1_700_000_000.0, roll_deg=10.0,
                 nan_at=(), jump_at=None, skip_gps=False, seed=1):
    """A steady flight at constant roll, heading 90°, 20 m/s east, with every stream
    and realistic sensor noise (seeded), so that no value is frozen."""
    rng = random.Random(seed)
    noise = lambda sigma: rng.gauss(0.0, sigma)  # noqa: E731
    w = TlogWriter(path)
    n = int(seconds * imu_hz)
    roll = math.radians(roll_deg)
    for i in range(n):
        t = t0_boot + i / imu_hz
        if jump_at is not None and t >= jump_at:
            t += 100.0
        lt = log0 + i / imu_hz + 0.003
        ms = int(t * 1000)
        if i == 0 or i % imu_hz == 0:
            w.add(lt, mav2.MAVLink_heartbeat_message(1, 3, 217, 15, 4, 3))
        zacc = int(-1000 * math.cos(roll) + noise(8))
        yacc = int(1000 * math.sin(roll) + noise(8))
        w.add(lt, mav2.MAVLink_raw_imu_message(int(t * 1e6), int(noise(8)), yacc, zacc, int(noise(3)),
                                               int(noise(3)), int(noise(3)), int(200 + noise(3)),
                                               int(noise(3)), int(400 + noise(3))))
        if i % max(imu_hz // 4, 1) == 0:
            value = float("nan") if i in nan_at else roll + noise(0.002)
            w.add(lt + 0.001, mav2.MAVLink_attitude_message(ms, value, 0.02 + noise(0.002),
                                                            math.pi / 2 + noise(0.002), 0, 0, 0.05))
            w.add(lt + 0.002, mav2.MAVLink_vfr_hud_message(18.0 + noise(0.2), 20.0 + noise(0.1), 90, 50,
                                                           300.0 + noise(0.3), noise(0.2)))
        if i % max(imu_hz // 10, 1) == 0:
            w.add(lt + 0.001, mav2.MAVLink_scaled_pressure_message(ms, 977.0 + noise(0.03),
                                                                   2.0 + noise(0.05), 1500))
        if not skip_gps and i % max(imu_hz // 5, 1) == 0:
            east_m = 20.0 * (t - t0_boot)
            lon = -798_995_372 + int(east_m / (111_320.0 * math.cos(math.radians(40.59))) * 1e7 + noise(5))
            w.add(lt + 0.002, mav2.MAVLink_gps_raw_int_message(
                int(t * 1e6), 3, 405_914_601 + int(noise(5)), lon, int(300_000 + noise(300)), 80, 120,
                int(2000 + noise(5)), int(9000 + noise(10)), 12))
    return w.save()
