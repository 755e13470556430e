"""The ALFA-like flights of benchmarks/bench_alfa_like.py have the form of the real
alfa_2hz tlogs (their README): message set, rates, same-time ATTITUDE before each
RAW_IMU, no magnetometer, GPS_RAW_INT and GLOBAL_POSITION_INT from one velocity."""

import math
from collections import Counter

import numpy as np

from benchmarks.alfa_like import alfa_like_frames, source_scenario
from companion.sim import simulate
from companion.testing.perturb import read_frames


def test_simulated_flight_rebuilt_like_alfa_2hz(tmp_path):
    res = simulate(source_scenario("turns", 10.0, 200.0, "moderate", 90.0), duration_s=40.0, seed=3,
                   out_path=tmp_path / "src.tlog")
    frames = alfa_like_frames(read_frames(res.tlog_path), seed=3)
    kinds = Counter(f.kind for f in frames)
    assert set(kinds) == {"ATTITUDE", "RAW_IMU", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "HEARTBEAT"}
    assert kinds["ATTITUDE"] == kinds["RAW_IMU"] and kinds["GPS_RAW_INT"] == kinds["GLOBAL_POSITION_INT"]
    imu = [f for f in frames if f.kind == "RAW_IMU"]
    dt = np.diff([f.msg.time_usec for f in imu]) / 1e6
    assert 0.35 <= float(np.median(dt)) <= 0.45 and dt.min() >= 0.1 and dt.max() <= 0.65  # ~2.5 Hz
    assert all(f.msg.xmag == f.msg.ymag == f.msg.zmag == 0 for f in imu)
    for i, f in enumerate(frames):
        if f.kind == "RAW_IMU":  # the same-time ATTITUDE just before it, log time = autopilot time
            before = frames[i - 1]
            assert before.kind == "ATTITUDE" and before.msg.time_boot_ms * 1000 == f.msg.time_usec
            assert before.t == f.t
    gps = [f for f in frames if f.kind == "GPS_RAW_INT"]
    gpi = [f for f in frames if f.kind == "GLOBAL_POSITION_INT"]
    assert 3.6 <= len(gps) / 40.0 <= 4.6  # ~4.1 Hz
    for a, b in zip(gps, gpi):
        assert a.msg.time_usec == b.msg.time_boot_ms * 1000 and b.msg.hdg == 65535
        assert (a.msg.lat, a.msg.lon, a.msg.alt) == (b.msg.lat, b.msg.lon, b.msg.alt)
        assert abs(a.msg.vel - math.hypot(b.msg.vx, b.msg.vy)) <= 1.0
