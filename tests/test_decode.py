"""Decoded values against hand-computed ones from the raw MAVLink fields."""

import math

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav2

from mavlink_bridge.decode import Decoder, G0
from mavlink_bridge.logs import open_log
from companion.samples import AirDataSample, AttitudeSample, GpsSample, ImuSample, MagSample
from real_data import ALFA_TLOG, require


def _mav():
    return mav2.MAVLink(None, srcSystem=1, srcComponent=1)


def _roundtrip(msg):
    """Encode to real MAVLink 2 bytes and parse them back, as a link would."""
    m = _mav()
    data = msg.pack(m)
    parser = _mav()
    out = parser.parse_buffer(data)
    assert out and len(out) == 1
    return out[0]


def test_real_log_first_raw_imu_matches_hand_computation():
    conn = mavutil.mavlink_connection(str(require(ALFA_TLOG)), robust_parsing=True)
    decoder = Decoder()
    msg = conn.recv_match(type="RAW_IMU")
    samples = decoder.decode(msg, msg._timestamp)
    imu = next(s for s in samples if isinstance(s, ImuSample))
    mag = next(s for s in samples if isinstance(s, MagSample))
    # ArduPilot RAW_IMU: mG, mrad/s, mGauss; time_usec since boot.
    assert imu.time_s == pytest.approx(msg.time_usec * 1e-6)
    assert imu.specific_force_m_s2 == pytest.approx((msg.xacc * 1e-3 * 9.80665, msg.yacc * 1e-3 * 9.80665,
                                                     msg.zacc * 1e-3 * 9.80665))
    assert imu.gyro_rad_s == pytest.approx((msg.xgyro / 1000, msg.ygyro / 1000, msg.zgyro / 1000))
    assert mag.field_gauss == pytest.approx((msg.xmag / 1000, msg.ymag / 1000, msg.zmag / 1000))
    # The first RAW_IMU of this log: xacc=183 mG -> 1.7946 m/s^2, xgyro=2018 mrad/s.
    assert imu.specific_force_m_s2[0] == pytest.approx(1.79462, abs=1e-4)
    assert imu.gyro_rad_s[0] == pytest.approx(2.018)


def test_real_log_gps_pressure_attitude_wind_units():
    conn = mavutil.mavlink_connection(str(require(ALFA_TLOG)), robust_parsing=True)
    decoder = Decoder()
    seen = {}
    while len(seen) < 5:
        msg = conn.recv_match(type=["GPS_RAW_INT", "SCALED_PRESSURE", "ATTITUDE", "WIND", "VFR_HUD"])
        if msg.get_type() not in seen:
            seen[msg.get_type()] = (msg, decoder.decode(msg, msg._timestamp)[0])
    msg, gps = seen["GPS_RAW_INT"]
    assert isinstance(gps, GpsSample)
    assert math.degrees(gps.lat_rad) == pytest.approx(msg.lat * 1e-7)
    assert gps.alt_msl_m == pytest.approx(msg.alt / 1000)
    assert gps.ground_speed_m_s == pytest.approx(msg.vel / 100)
    assert math.degrees(gps.course_rad) == pytest.approx(msg.cog / 100)
    vn, ve = gps.vel_ne_m_s
    assert math.hypot(vn, ve) == pytest.approx(msg.vel / 100)
    msg, air = seen["SCALED_PRESSURE"]
    assert air.static_pressure_pa == pytest.approx(msg.press_abs * 100)  # hPa -> Pa
    assert air.diff_pressure_pa == pytest.approx(msg.press_diff * 100)
    assert air.temperature_k == pytest.approx(msg.temperature / 100 + 273.15)  # cdegC
    msg, att = seen["ATTITUDE"]
    assert isinstance(att, AttitudeSample)
    assert att.roll_rad == pytest.approx(msg.roll) and att.pitch_rad == pytest.approx(msg.pitch)
    assert att.yaw_rad == pytest.approx(msg.yaw % (2 * math.pi))
    msg, wind = seen["WIND"]
    # WIND.direction is where the wind comes FROM: the velocity points the other way.
    speed = math.hypot(wind.wind_ned_m_s[0], wind.wind_ned_m_s[1])
    assert speed == pytest.approx(msg.speed)
    towards = math.degrees(math.atan2(wind.wind_ned_m_s[1], wind.wind_ned_m_s[0])) % 360
    assert towards == pytest.approx((msg.direction + 180) % 360, abs=1e-6)
    msg, hud = seen["VFR_HUD"]
    assert hud.ias_m_s == pytest.approx(msg.airspeed) and hud.climb_rate_m_s == pytest.approx(msg.climb)
    assert math.isnan(hud.time_s)  # VFR_HUD has no time: the time base fills it


def test_real_log_message_set_rates_and_bad_frames():
    source = open_log(require(ALFA_TLOG))
    decoder = Decoder()
    for msg, log_time in source:
        decoder.decode(msg, log_time)
    stats = decoder.stats.to_dict()
    assert stats["messages"] > 25_000
    assert 5 <= stats["bad_frames"] <= 30  # README: ~13 bad frames
    decoded = stats["decoded"]
    # RAW_IMU at 10 Hz over ~132 s, ATTITUDE at 2.5 Hz (each RAW_IMU gives IMU + mag)
    assert 1200 <= decoded["RAW_IMU"] / 2 <= 1400
    assert 300 <= decoded["ATTITUDE"] <= 360
    assert decoded["GPS_RAW_INT"] > 600
    assert stats["rejected"] == {}


def test_highres_imu_px4_units_and_instances():
    decoder = Decoder()
    msg = _roundtrip(mav2.MAVLink_highres_imu_message(
        123_456_789, 0.1, -0.2, -9.8, 0.01, 0.02, -0.03, 0.2, 0.01, 0.4, 1013.25, 0.5, 0.0, 21.0,
        0x1FFF, 2))
    samples = decoder.decode(msg, 5.0)
    imu = next(s for s in samples if isinstance(s, ImuSample))
    air = next(s for s in samples if isinstance(s, AirDataSample))
    assert imu.instance == 2 and imu.time_s == pytest.approx(123.456789)
    assert imu.specific_force_m_s2 == pytest.approx((0.1, -0.2, -9.8))
    assert air.static_pressure_pa == pytest.approx(101325.0) and air.diff_pressure_pa == pytest.approx(50.0)
    assert air.temperature_k == pytest.approx(294.15)


def test_scaled_imu2_and_quaternion_attitude():
    decoder = Decoder()
    msg = _roundtrip(mav2.MAVLink_scaled_imu2_message(1500, 0, 0, -1000, 0, 0, 100, 200, 0, 400))
    imu = decoder.decode(msg, 0.0)[0]
    assert imu.instance == 1 and imu.time_s == pytest.approx(1.5)
    assert imu.specific_force_m_s2[2] == pytest.approx(-G0)
    assert imu.gyro_rad_s[2] == pytest.approx(0.1)
    half = math.radians(30) / 2  # pure roll of 30 degrees
    msg = _roundtrip(mav2.MAVLink_attitude_quaternion_message(2000, math.cos(half), math.sin(half), 0, 0, 0, 0, 0))
    att = decoder.decode(msg, 0.0)[0]
    assert math.degrees(att.roll_rad) == pytest.approx(30.0, abs=1e-4)
    assert att.pitch_rad == pytest.approx(0.0, abs=1e-6)


def test_nan_and_out_of_range_fields_are_counted_not_fatal():
    decoder = Decoder()
    bad_att = _roundtrip(mav2.MAVLink_attitude_message(100, float("nan"), 0.0, 0.0, 0, 0, 0))
    assert decoder.decode(bad_att, 0.0) == []
    far_gps = _roundtrip(mav2.MAVLink_gps_raw_int_message(1, 3, 950_000_000, 0, 0, 100, 100, 100, 0, 10))
    assert decoder.decode(far_gps, 0.0) == []
    hud = _roundtrip(mav2.MAVLink_vfr_hud_message(float("inf"), 10.0, 90, 50, 100.0, 0.0))
    assert decoder.decode(hud, 0.0) == []
    rejected = decoder.stats.rejected
    assert rejected["ATTITUDE: non-finite field"] == 1
    assert any(k.startswith("GPS_RAW_INT: latitude out of range") for k in rejected)
    assert any(k.startswith("VFR_HUD: non-finite") for k in rejected)


def test_heartbeats_from_ground_stations_are_not_the_vehicle():
    decoder = Decoder()
    gcs = _roundtrip(mav2.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    assert decoder.decode(gcs, 0.0) == []
    plane = _roundtrip(mav2.MAVLink_heartbeat_message(1, 3, 217, 15, 4, 3))
    (vehicle,) = decoder.decode(plane, 0.0)
    assert vehicle.mav_type == 1 and vehicle.autopilot == 3 and decoder.autopilot == 3


def test_imu_instance_is_the_id_field_not_the_message_id():
    # MAVLink 1 RAW_IMU (real log) has no `id` extension: instance 0, not 27 (RAW_IMU's msg id)
    conn = mavutil.mavlink_connection(str(require(ALFA_TLOG)), robust_parsing=True)
    msg = conn.recv_match(type="RAW_IMU")
    assert Decoder().decode(msg, 0.0)[0].instance == 0
    msg = _roundtrip(mav2.MAVLink_raw_imu_message(1, 0, 0, -1000, 0, 0, 0, 0, 0, 0, 2, 0))
    assert Decoder().decode(msg, 0.0)[0].instance == 2


def test_dataflash_gps_with_absurd_vertical_speed_is_rejected():
    # found by tests/test_fuzz_logs.py: a corrupted VZ float reached the samples
    from types import SimpleNamespace

    msg = SimpleNamespace(TimeUS=1_000_000, I=0, Status=3, Lat=40.6, Lng=-79.9, Alt=300.0,
                          Spd=20.0, GCrs=90.0, VZ=-7.8e19, NSats=10, get_type=lambda: "GPS")
    decoder = Decoder()
    assert decoder.decode(msg, 0.0) == []
    assert any(k.startswith("GPS: vertical speed out of range") for k in decoder.stats.rejected)


def test_dataflash_gps_with_nan_course_is_rejected():
    # found by tests/test_fuzz_logs.py: a NaN GCrs float reached the GPS reference
    # (estimates.csv ref_track_deg = nan) and the NED velocity built from it
    from types import SimpleNamespace

    msg = SimpleNamespace(TimeUS=1_000_000, I=0, Status=3, Lat=40.6, Lng=-79.9, Alt=300.0,
                          Spd=20.0, GCrs=float("nan"), VZ=0.5, NSats=10, get_type=lambda: "GPS")
    decoder = Decoder()
    assert decoder.decode(msg, 0.0) == []
    assert any(k.startswith("GPS: non-finite course") for k in decoder.stats.rejected)
