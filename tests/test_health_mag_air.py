"""Issue 14 soft faults and the 2.5 Hz false alarm: the compass field against the AHRS
rotation (``mag~ahrs_rotation``, a disturbance ⟂ the Earth field), the 4 s mean of
gyro − AHRS rates (a scale error in gentle turns), and the airspeed of an IAS-only
stream converted at the density of the last static pressure."""

import dataclasses
import math

import pytest

from companion.health import HealthConfig
from companion.health.buffers import SampleBuffers
from companion.health.checkbase import CheckStatus
from companion.health.checks_inertial import GyroVsAhrsRateSlow
from companion.health.checks_mag import rotate_field
from companion.physics import RHO0, air_density_kg_m3
from companion.samples import AirDataSample, ImuSample, MagSample

from test_health_crosschecks import T_FAULT, first_after, flight, run


# ------------------------------------------------------ mag~ahrs_rotation
def test_rotate_field_solves_db_dt_equals_b_cross_omega():
    # dB_b/dt = B_b × ω: a field along x seen from a body yawing at +0.5 rad/s for 1 s
    # turns by −0.5 rad about z; small steps of the same ODE agree
    b, w = (0.3, 0.0, 0.4), (0.0, 0.0, 0.5)
    exact = rotate_field(b, w, 1.0)
    assert exact == pytest.approx((0.3 * math.cos(0.5), -0.3 * math.sin(0.5), 0.4), abs=1e-12)
    x = b
    for _ in range(10000):
        cross = (x[1] * w[2] - x[2] * w[1], x[2] * w[0] - x[0] * w[2], x[0] * w[1] - x[1] * w[0])
        x = tuple(xi + 1e-4 * ci for xi, ci in zip(x, cross))
    assert exact == pytest.approx(x, abs=1e-4)
    assert math.dist(rotate_field(b, (0.2, -0.1, 0.3), 0.7), (0, 0, 0)) == pytest.approx(0.5)


def _perpendicular_disturbance(amp_gauss):
    """A body-frame disturbance of ``amp_gauss`` kept ⟂ the measured field: |B|
    changes by only amp²/2|B| (3 µT for 17.5 µT on 0.49 G), under mag~earth_field's 5σ."""
    def fault(s):
        if not isinstance(s, MagSample):
            return s
        bx, by, bz = s.field_gauss
        # B × z_body, normalised: perpendicular to B
        px, py = by, -bx
        n = math.hypot(px, py)
        return dataclasses.replace(s, field_gauss=(bx + amp_gauss * px / n,
                                                   by + amp_gauss * py / n, bz))
    return fault


def test_field_disturbance_perpendicular_to_the_earth_field_is_seen_by_the_rotation_check():
    fault = _perpendicular_disturbance(0.175)
    _, snaps, alarms = run(flight(fault=fault, duration=100.0))
    first = first_after(alarms)
    assert first is not None and first.sensor == "mag", first
    assert first.time_s - (100.0 + T_FAULT) <= 3.0
    assert "mag~ahrs_rotation" in first.reason
    assert not [e for e in alarms if e.time_s < 100.0 + T_FAULT]


def test_without_the_rotation_check_the_perpendicular_disturbance_is_missed():
    # what the check adds: the field magnitude alone does not see it within 10 s
    fault = _perpendicular_disturbance(0.175)
    _, _, alarms = run(flight(fault=fault, duration=100.0), HealthConfig(mag_rotation_check=False))
    first = first_after(alarms)
    assert first is None or first.time_s - (100.0 + T_FAULT) > 10.0, first


def test_clean_turning_flight_keeps_the_rotation_check_quiet_and_running():
    _, snaps, alarms = run(flight(duration=90.0))
    assert alarms == []
    check = snaps[-1].diagnostics["health_checks"]["mag~ahrs_rotation"]
    assert check.available and not check.active and abs(check.z) < 3.0


# ------------------------------------------------------ airspeed density
def test_ias_only_stream_uses_the_density_of_the_last_static_pressure():
    # 900 m ISA: SCALED_PRESSURE gives p, T and the pitot Δp; VFR_HUD the IAS alone.
    # Converted at sea-level density, the VFR_HUD airspeed read TAS − 2.3 m/s and the
    # buffer alternated between the two (the 2.5 Hz false alarm of issue 14)
    p, temp, tas = 91_165.0, 282.3, 52.0
    rho = air_density_kg_m3(p, temp)
    ias = tas * math.sqrt(rho / RHO0)
    buf = SampleBuffers()
    buf.add_air(AirDataSample(1.0, 1.0, diff_pressure_pa=0.5 * rho * tas * tas,
                              static_pressure_pa=p, temperature_k=temp, source="SCALED_PRESSURE"))
    assert buf.tas[1] == pytest.approx(tas, abs=1e-6)
    buf.add_air(AirDataSample(1.1, 1.1, ias_m_s=ias, source="VFR_HUD"))
    assert buf.tas == (1.1, pytest.approx(tas, abs=1e-6))
    # without any static pressure yet: standard sea level, as before
    fresh = SampleBuffers()
    fresh.add_air(AirDataSample(1.0, 1.0, ias_m_s=ias, source="VFR_HUD"))
    assert fresh.tas[1] == pytest.approx(ias)


def test_jsbsim_flight_at_2_5_hz_has_no_airspeed_false_alarm(tmp_path):
    # the bench_health flight (pattern, IMU and ATTITUDE at 2.5 Hz, seed 803) that
    # failed the airspeed at t = 204.7 s on main: airspeed~gps_wind −4.9 m/s
    from benchmarks.bench_health import alarms, decode, run as bench_run
    from companion.sim.runner import simulate
    from companion.sim.scenario import load_scenario

    sc = load_scenario("pattern")
    sc = dataclasses.replace(sc, telemetry=dataclasses.replace(sc.telemetry, imu_hz=2.5,
                                                               attitude_hz=2.5))
    simulate(sc, duration_s=240.0, seed=803, out_path=tmp_path / "f.tlog")
    events, _, duration = bench_run(decode(tmp_path / "f.tlog"))
    assert duration > 230.0
    assert [f"{e.time_s:.1f} {e.sensor}: {e.reason}" for e in alarms(events)] == []


# ------------------------------------------------------ gyro~ahrs_rate.slow
def _gyro_scale(k):
    def fault(s):
        if not isinstance(s, ImuSample):
            return s
        return dataclasses.replace(s, gyro_rad_s=tuple(k * w for w in s.gyro_rad_s))
    return fault


def test_gyro_scale_in_gentle_turns_is_seen_by_the_4s_mean_and_isolated():
    # ×1.2 in turns of at most 0.15 rad/s: (k − 1)ω ≤ 0.03 rad/s, 3σ of the 0.6 s check
    _, _, alarms = run(flight(fault=_gyro_scale(1.2), duration=100.0))
    first = first_after(alarms)
    assert first is not None and first.sensor == "gyro", first
    assert first.time_s - (100.0 + T_FAULT) <= 10.0
    assert "gyro~ahrs_rate.slow" in first.reason
    assert not [e for e in alarms if e.time_s < 100.0 + T_FAULT]


def test_without_the_4s_mean_the_gentle_gyro_scale_error_is_missed(monkeypatch):
    monkeypatch.setattr(GyroVsAhrsRateSlow, "evaluate",
                        lambda self, now, epoch: CheckStatus(self.name, self.sources, False))
    _, _, alarms = run(flight(fault=_gyro_scale(1.2), duration=100.0))
    assert first_after(alarms) is None
