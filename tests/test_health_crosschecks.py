"""Each cross-check on a synthetic coordinated flight with exact kinematics.

The flight: 20 m/s true airspeed at 500 m, turning back and forth (coordinated,
tan φ = V·ω/g), in a (3, −2) m/s wind; sensors at ArduPlane-like rates (IMU, air
data, AHRS 10 Hz, GPS 5 Hz) with small white noise. A fault is a function applied
to the samples after ``t_fault``; the health monitor runs alone in a Core.
"""

import dataclasses
import math

import numpy as np
import pytest

from companion.core import Core
from companion.health import HealthConfig, HealthMonitor
from companion.health.geo import G, body_from_ned
from companion.samples import AirDataSample, AttitudeSample, GpsSample, ImuSample, MagSample

V, ALT, WIND = 20.0, 500.0, (3.0, -2.0)
LAT0, LON0, R = math.radians(47.0), math.radians(8.0), 6_378_137.0
MAG_NED = (0.2, 0.02, 0.45)
P500, RHO500, T500 = 95_461.0, 1.1673, 284.9
T_FAULT = 60.0


def flight(duration=90.0, fault=None, second_imu=False, seed=0):
    rng = np.random.default_rng(seed)
    dt = 0.01
    psi, n, e, phi_prev = 0.3, 0.0, 0.0, 0.0
    out = []
    for k in range(int(duration / dt) + 1):
        t = 100.0 + k * dt
        omega = 0.15 * math.sin(2 * math.pi * k * dt / 40.0)
        phi = math.atan(V * omega / G)
        p = (phi - phi_prev) / dt if k else 0.0
        phi_prev = phi
        vn, ve = V * math.cos(psi) + WIND[0], V * math.sin(psi) + WIND[1]
        a_ned = (-V * omega * math.sin(psi), V * omega * math.cos(psi), 0.0)
        rates = (p, omega * math.sin(phi), omega * math.cos(phi))
        if k % 10 == 0:  # 10 Hz
            f = body_from_ned(phi, 0.0, psi, (a_ned[0], a_ned[1], -G))
            imu = ImuSample(t, t, tuple(x + rng.normal(0, 0.05) for x in f),
                            tuple(x + rng.normal(0, 0.003) for x in rates), 0, "RAW_IMU")
            out.append(imu)
            if second_imu:
                out.append(dataclasses.replace(
                    imu, specific_force_m_s2=tuple(x + rng.normal(0, 0.05) for x in f),
                    gyro_rad_s=tuple(x + rng.normal(0, 0.003) for x in rates), instance=1,
                    source="SCALED_IMU2"))
            m = body_from_ned(phi, 0.0, psi, MAG_NED)
            out.append(MagSample(t, t, tuple(x + rng.normal(0, 0.002) for x in m), 0, "RAW_IMU"))
            out.append(AirDataSample(t, t, diff_pressure_pa=0.5 * RHO500 * V * V + rng.normal(0, 0.5),
                                     static_pressure_pa=P500 + rng.normal(0, 1.0),
                                     temperature_k=T500, source="SCALED_PRESSURE"))
            out.append(AttitudeSample(t, t, phi + rng.normal(0, 0.002), rng.normal(0, 0.002),
                                      psi % (2 * math.pi), rates, "ATTITUDE"))
        if k % 20 == 0:  # 5 Hz
            gn, ge = n + rng.normal(0, 0.2), e + rng.normal(0, 0.2)
            gvn, gve = vn + rng.normal(0, 0.05), ve + rng.normal(0, 0.05)
            out.append(GpsSample(t, t, 3, lat_rad=LAT0 + gn / R,
                                 lon_rad=LON0 + ge / (R * math.cos(LAT0)),
                                 alt_msl_m=ALT + rng.normal(0, 0.3), vel_ned_m_s=(gvn, gve, 0.0),
                                 ground_speed_m_s=math.hypot(gvn, gve),
                                 course_rad=math.atan2(gve, gvn) % (2 * math.pi),
                                 h_acc_m=1.0, v_acc_m=1.5, satellites=12, source="GPS_RAW_INT"))
        psi += omega * dt
        n += vn * dt
        e += ve * dt
    if fault is not None:
        out = [fault(s) if s.time_s >= 100.0 + T_FAULT else s for s in out]
        out = [s for s in out if s is not None]
    return out


def run(samples, config=None):
    monitor = HealthMonitor(config or HealthConfig())
    core = Core([monitor])
    snaps = [snap for s in samples if (snap := core.push(s)) is not None]
    events = [e for snap in snaps for e in snap.events]
    alarms = [e for e in events if e.state in ("suspect", "failed")]
    return monitor, snaps, alarms


def first_after(alarms, t=100.0 + T_FAULT):
    after = [e for e in alarms if e.time_s >= t]
    return after[0] if after else None


def only(kind, fn):
    return lambda s: fn(s) if isinstance(s, kind) else s


@pytest.fixture(scope="module")
def clean():
    return run(flight(second_imu=True), HealthConfig(mag_gps_heading_check=True))


def test_clean_flight_no_alarm_and_checks_available(clean):
    monitor, snaps, alarms = clean
    assert alarms == []
    checks = snaps[-1].diagnostics["health_checks"]
    for name in ("gyro~ahrs_rate", "accel~gps", "imu0~imu1.accel", "imu0~imu1.gyro",
                 "airspeed~gps_wind", "baro~gps_alt", "baro~gps_climb", "mag~gps_heading",
                 "gps_jump", "gps_pos~vel"):
        assert checks[name].available and checks[name].as_dict()["available"], name
        assert not checks[name].active, name
    wind = snaps[-1].diagnostics["health_wind_ne_m_s"]
    assert wind[0] == pytest.approx(WIND[0], abs=0.7) and wind[1] == pytest.approx(WIND[1], abs=0.7)
    assert snaps[-1].values["health_failed_mask"] == 0


def _assert_isolated(alarms, sensor, within_s, check=None, snaps=None):
    first = first_after(alarms)
    assert first is not None, f"{sensor} fault not detected"
    assert first.sensor == sensor, (first.sensor, first.reason)
    assert first.time_s - (100.0 + T_FAULT) <= within_s
    assert not [e for e in alarms if e.time_s < 100.0 + T_FAULT]
    if check is not None:
        assert check in first.reason
    return first


def test_airspeed_bias_vs_gps_and_learned_wind():
    fault = only(AirDataSample, lambda s: dataclasses.replace(  # +7 m/s, noise kept
        s, diff_pressure_pa=s.diff_pressure_pa * ((V + 7.0) / V) ** 2))
    _, _, alarms = run(flight(fault=fault))
    _assert_isolated(alarms, "airspeed", 3.0, "airspeed~gps_wind")


def test_baro_bias_vs_gps_altitude():
    fault = only(AirDataSample, lambda s: dataclasses.replace(
        s, static_pressure_pa=s.static_pressure_pa - 12.0 * 15.0))  # ~15 m higher
    _, _, alarms = run(flight(fault=fault))
    _assert_isolated(alarms, "baro", 3.0, "baro~gps")


def test_baro_drift_vs_gps_climb_rate():
    fault = only(AirDataSample, lambda s: dataclasses.replace(
        s, static_pressure_pa=s.static_pressure_pa - 12.0 * 1.5 * (s.time_s - 100.0 - T_FAULT)))
    monitor, _, alarms = run(flight(fault=fault))
    _assert_isolated(alarms, "baro", 5.0, "baro~gps")


def test_gps_position_jump_vs_dead_reckoning_is_hard():
    fault = only(GpsSample, lambda s: dataclasses.replace(s, lat_rad=s.lat_rad + 60.0 / R))
    _, _, alarms = run(flight(fault=fault))
    first = _assert_isolated(alarms, "gps", 1.0, "gps_jump")
    assert first.state == "failed"


def _rotate_z(v, angle):
    c, s_ = math.cos(angle), math.sin(angle)
    return (c * v[0] - s_ * v[1], s_ * v[0] + c * v[1], v[2])


def test_mag_heading_vs_gps_derived_heading():
    # the magnetometer turned 25 deg on its mount: a constant heading error
    fault = only(MagSample, lambda s: dataclasses.replace(
        s, field_gauss=_rotate_z(s.field_gauss, math.radians(25.0))))
    _, _, alarms = run(flight(fault=fault, duration=100.0), HealthConfig(mag_gps_heading_check=True))
    _assert_isolated(alarms, "mag", 5.0, "mag~gps_heading")


def test_gyro_bias_vs_ahrs_rates():
    fault = only(ImuSample, lambda s: dataclasses.replace(
        s, gyro_rad_s=(s.gyro_rad_s[0], s.gyro_rad_s[1], s.gyro_rad_s[2] + 0.08)))
    _, _, alarms = run(flight(fault=fault))
    _assert_isolated(alarms, "gyro", 3.0, "gyro~ahrs_rate")


def test_accel_bias_vs_gps_kinematics():
    """accel~gps fires; with nothing else that sees the AHRS attitude (this monitor
    runs without the EKF and the estimators) an accelerometer bias and an AHRS
    attitude bias look alike, so nobody is named. (Before issue H3 the AHRS's rate
    checks, which cannot see an attitude, "exonerated" it and the accelerometer was
    named; the same reasoning failed the healthy accelerometer for a biased AHRS.
    With the attitude vote the bias is isolated: bench_health accel:bias=2.0.)"""
    fault = only(ImuSample, lambda s: dataclasses.replace(
        s, specific_force_m_s2=(s.specific_force_m_s2[0] + 5.0, *s.specific_force_m_s2[1:])))
    _, snaps, alarms = run(flight(fault=fault))
    assert alarms == []
    iso = snaps[-1].diagnostics["health_isolation"]
    assert "accel~gps" in iso["active"] and iso["sensor"] is None
    assert "cannot tell accel / ahrs apart" in iso["reason"]


def test_two_imus_disagree_second_one_named_no_sensor_failed():
    def fault(s):
        if isinstance(s, ImuSample) and s.instance == 1:
            return dataclasses.replace(s, gyro_rad_s=(s.gyro_rad_s[0] + 0.1, *s.gyro_rad_s[1:]))
        return s
    monitor, snaps, alarms = run(flight(fault=fault, second_imu=True))
    assert alarms == []  # the primary gyro agrees with the AHRS: the second IMU is odd
    iso = snaps[-1].diagnostics["health_isolation"]
    assert iso["sensor"] == "imu1_gyro" and "imu0~imu1.gyro" in iso["active"]


def test_airspeed_loss_is_a_timeout_within_one_second():
    fault = only(AirDataSample, lambda s: dataclasses.replace(s, diff_pressure_pa=None))
    _, _, alarms = run(flight(fault=fault))
    first = _assert_isolated(alarms, "airspeed", 1.0)
    assert first.state == "failed" and "no airspeed data" in first.reason


def test_bad_input_never_crashes_and_single_bad_frames_are_no_fault():
    samples = flight(duration=70.0)
    nan3 = (math.nan, math.nan, math.nan)
    bad = []
    for i, s in enumerate(samples):
        if i % 97 == 5:  # an isolated corrupted frame now and then
            if isinstance(s, ImuSample):
                s = dataclasses.replace(s, gyro_rad_s=nan3)
            elif isinstance(s, GpsSample):
                s = dataclasses.replace(s, lat_rad=math.nan, vel_ned_m_s=None, course_rad=None)
            elif isinstance(s, AirDataSample):
                s = dataclasses.replace(s, diff_pressure_pa=math.inf, static_pressure_pa=-5.0)
            elif isinstance(s, AttitudeSample):
                s = dataclasses.replace(s, roll_rad=math.nan, rates_rad_s=None)
            elif isinstance(s, MagSample):
                s = dataclasses.replace(s, field_gauss=(1e9, 0.0, 0.0))
        bad.append(s)
    bad.insert(300, dataclasses.replace(bad[299], time_s=bad[299].time_s - 5.0))  # time backwards
    monitor, snaps, alarms = run(bad)
    assert snaps and alarms == []
    assert sum(v.errors for streams in monitor.validators.values() for v in streams.values()) > 10
