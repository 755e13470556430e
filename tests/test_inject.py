"""The --inject syntax and what each mode does to the samples."""

import math

import pytest

from companion.inject import InjectionSpecError, Injector, parse_injection
from companion.samples import AirDataSample, AttitudeSample, GpsSample, ImuSample, MagSample


def test_parse_examples_from_the_readme():
    inj = parse_injection("gps:loss@300:330")
    assert (inj.sensor, inj.mode, inj.value, inj.start_s, inj.end_s) == ("gps", "loss", None, 300, 330)
    inj = parse_injection("gyro:bias=0.05@100")
    assert (inj.sensor, inj.mode, inj.value, inj.start_s, inj.end_s) == ("gyro", "bias", 0.05, 100, None)
    for spec in ["ahrs:loss@120", "airspeed:stuck@200", "baro:drift=0.5@60", "mag:noise=20@90",
                 "accel:scale=1.2@150", "gps:jump=50@10:11"]:
        assert parse_injection(spec).spec == spec


@pytest.mark.parametrize("spec, words", [
    ("gps-loss@3", "expected SENSOR:MODE"),
    ("sonar:loss@3", "unknown sensor 'sonar'"),
    ("gps:explode@3", "unknown mode 'explode'"),
    ("gyro:bias@3", "needs a value"),
    ("gps:loss=3@3", "takes no value"),
    ("gyro:bias=abc@3", "'abc' is not a number"),
    ("gps:loss@30:10", "must be after start"),
    ("gps:loss@-1", "start time must be >= 0"),
    ("mag:noise=-1@3", "must be >= 0"),
])
def test_malformed_specs_name_the_problem(spec, words):
    with pytest.raises(InjectionSpecError) as err:
        parse_injection(spec)
    assert words in str(err.value)


def imu(t):
    return ImuSample(t, t, (1.0, 2.0, -9.8), (0.1, 0.2, 0.3), 0, "RAW_IMU")


def test_window_and_modes_on_imu():
    injector = Injector([parse_injection("gyro:bias=0.05@1:2"), parse_injection("accel:scale=2@1.5:2")])
    out = [injector.apply(imu(t)) for t in (0.0, 1.0, 1.5, 2.0)]
    assert out[0].gyro_rad_s == (0.1, 0.2, 0.3)
    assert out[1].gyro_rad_s == pytest.approx((0.15, 0.25, 0.35))
    assert out[1].specific_force_m_s2 == (1.0, 2.0, -9.8)
    assert out[2].specific_force_m_s2 == pytest.approx((2.0, 4.0, -19.6))
    assert out[3].gyro_rad_s == (0.1, 0.2, 0.3)  # END is exclusive


def test_loss_drops_whole_streams_and_blanks_shared_fields():
    injector = Injector([parse_injection("ahrs:loss@0"), parse_injection("accel:loss@0"),
                         parse_injection("airspeed:loss@0")])
    att = AttitudeSample(0.0, 0.0, 0.1, 0.2, 0.3)
    assert injector.apply(att) is None
    s = injector.apply(imu(0.0))
    assert all(math.isnan(v) for v in s.specific_force_m_s2) and s.gyro_rad_s == (0.1, 0.2, 0.3)
    air = injector.apply(AirDataSample(0.0, 0.0, ias_m_s=20.0, baro_alt_m=100.0, source="VFR_HUD"))
    assert air.ias_m_s is None and air.baro_alt_m == 100.0


def test_stuck_drift_and_noise():
    injector = Injector([parse_injection("airspeed:stuck@1"), parse_injection("baro:drift=0.5@1")])
    vals = [injector.apply(AirDataSample(t, t, ias_m_s=20.0 + t, baro_alt_m=100.0, climb_rate_m_s=0.0,
                                         source="VFR_HUD")) for t in (0.0, 1.0, 3.0)]
    assert [v.ias_m_s for v in vals] == [20.0, 21.0, 21.0]
    assert vals[2].baro_alt_m == pytest.approx(101.0) and vals[2].climb_rate_m_s == pytest.approx(0.5)
    a = Injector([parse_injection("mag:noise=20@0")])
    b = Injector([parse_injection("mag:noise=20@0")])
    m = MagSample(0.0, 0.0, (0.2, 0.0, 0.4))
    out_a, out_b = a.apply(m), b.apply(m)
    assert out_a == out_b  # seeded: reproducible
    assert out_a.field_gauss != m.field_gauss
    assert max(abs(x - y) for x, y in zip(out_a.field_gauss, m.field_gauss)) < 1.0  # 20 uT = 0.2 G sigma


def test_gps_jump_moves_position_north():
    injector = Injector([parse_injection("gps:jump=100@0")])
    s = GpsSample(0.0, 0.0, 3, lat_rad=0.7, lon_rad=-1.4, alt_msl_m=300.0, ground_speed_m_s=20.0, course_rad=1.0)
    out = injector.apply(s)
    assert (out.lat_rad - s.lat_rad) * 6378137.0 == pytest.approx(100.0)
    assert out.lon_rad == s.lon_rad


def test_an_overflowing_ahrs_drift_gives_nan_not_an_exception():
    # found by test_fuzz_inject: drift=1.7e308 rad/s overflows the roll to inf,
    # and math.remainder(inf, 2π) raised out of the injector
    injector = Injector([parse_injection("ahrs:drift=1.7e+308@0")])
    injector.apply(AttitudeSample(0.0, 0.0, 0.1, 0.0, 1.0))
    out = injector.apply(AttitudeSample(1.25, 1.25, 0.17, 0.02, 1.57))
    assert math.isnan(out.roll_rad) and math.isnan(out.yaw_rad)
    assert -math.pi / 2 <= out.pitch_rad <= math.pi / 2
