"""Sensor models on synthetic truth traces (no JSBSim): their statistics and
geometry are what the docstrings say."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.sim.flight import TruthTrace
from companion.sim.scenario import Failure, GpsSection, ImuSection, MagSection, VibrationSection
from companion.sim.sensors.common import filtered_white_noise, first_order_lag, gauss_markov
from companion.sim.sensors.gps import simulate_gps
from companion.sim.sensors.imu import simulate_imu, vibration_field
from companion.sim.sensors.mag import earth_field_ned, simulate_mag

G = 9.80665


def _trace(n=20000, dt=0.005, rpm=2400.0, yaw=0.0, roll=0.0, pitch=0.0, vn=50.0, ve=0.0):
    z = np.zeros(n)
    arrays = {"t": np.arange(n) * dt, "fx": z.copy(), "fy": z.copy(), "fz": np.full(n, -G),
              "p": z.copy(), "q": z.copy(), "r": z.copy(), "rpm": np.full(n, rpm),
              "roll": np.full(n, roll), "pitch": np.full(n, pitch), "yaw": np.full(n, yaw),
              "lat_rad": np.full(n, math.radians(47.0)) + np.arange(n) * dt * vn / 6378137.0,
              "lon_rad": np.full(n, math.radians(8.0)), "alt_msl_m": np.full(n, 1000.0),
              "vn": np.full(n, vn), "ve": np.full(n, ve), "vd": z.copy()}
    return TruthTrace(dt=dt, boot_time_s=0.0, arrays=arrays)


def test_gauss_markov_std_and_correlation():
    rng = np.random.default_rng(1)
    x = gauss_markov(rng, 200000, 0.1, 2.0, 5.0, 1)[:, 0]
    assert np.std(x) == pytest.approx(2.0, rel=0.1)
    lag = 50  # 5 s = one correlation time: autocorrelation e^-1
    r = np.corrcoef(x[:-lag], x[lag:])[0, 1]
    assert r == pytest.approx(math.exp(-1), abs=0.05)


def test_first_order_lag_time_constant():
    y = first_order_lag(np.r_[np.zeros(10), np.ones(1000)], 0.01, 0.5)
    # 63 % of a step after one time constant (50 samples)
    assert y[10 + 50] == pytest.approx(1 - math.exp(-1), abs=0.02)


@pytest.mark.parametrize("rate, lpf", [(10.0, 20.0), (250.0, 30.0)])
def test_white_noise_std_follows_density_and_bandwidth(rate, lpf):
    rng = np.random.default_rng(2)
    x = filtered_white_noise(rng, 100000, rate, 0.003, lpf, 1)[1000:, 0]
    assert np.std(x) == pytest.approx(0.003 * math.sqrt(1.11 * lpf), rel=0.08)


def test_imu_deterministic_errors_scale_misalignment_bias():
    tr = _trace()
    idx = np.arange(0, tr.n, 20)  # 10 Hz
    p = ImuSection(accel_noise_density=0.0, gyro_noise_density=0.0, accel_bias_instability=0.0,
                   gyro_bias_instability=0.0, accel_bias_sigma=0.05, accel_scale_sigma=0.01,
                   misalignment_sigma_deg=0.5)
    vib = {"accel": np.zeros((tr.n, 3))}
    out = simulate_imu(tr, idx, 10.0, p, vib, np.random.default_rng(3))
    a = out["accel"]
    assert np.ptp(a, axis=0).max() < 1e-9  # no random parts left: constant
    # z reads -g scaled by ~1 %, x/y pick up misalignment (~0.5 deg ~ 0.09 m/s^2) + bias
    assert abs(a[0, 2] + G) < 0.3
    assert 1e-4 < abs(a[0, 0]) < 0.5 and 1e-4 < abs(a[0, 1]) < 0.5


def test_gyro_bias_step_failure():
    tr = _trace(n=4000)
    idx = np.arange(0, tr.n, 20)
    p = ImuSection(gyro_noise_density=0.0, gyro_bias_instability=0.0, gyro_bias_sigma=0.0)
    vib = {"accel": np.zeros((tr.n, 3))}
    f = Failure(kind="gyro_bias_step", start_s=5.0, duration_s=5.0, vector=(0.0, 0.01, 0.0))
    g = simulate_imu(tr, idx, 10.0, p, vib, np.random.default_rng(4), [f])["gyro"]
    t = tr["t"][idx]
    on = (t >= 5.0) & (t < 10.0)
    np.testing.assert_allclose(g[on, 1], 0.01, atol=1e-12)
    np.testing.assert_allclose(g[~on, 1], 0.0, atol=1e-12)


def test_vibration_frequency_follows_rpm_and_low_mode():
    tr = _trace(n=4000)
    tr.arrays["rpm"] = np.linspace(2400.0, 800.0, tr.n)
    v = VibrationSection(low_active_below_rpm=1300.0, low_rpm=(800.0, 1300.0), low_hz=(0.5, 3.5),
                         low_amp_m_s2=2.0)
    out = vibration_field(tr, v, 20.0, np.random.default_rng(5))
    f = out["freq_hz"]
    assert f[0] == pytest.approx(2400.0 / 60.0)  # order 1 dominates after the 20 Hz LPF
    assert f[-1] == pytest.approx(0.5, abs=0.01)  # low-frequency mode at the lowest RPM
    # the phase is continuous: no sample-to-sample jumps bigger than the signal allows
    a = out["accel"][:, 2]
    assert np.max(np.abs(np.diff(a))) < 2 * math.pi * 40 * 0.005 * 2.5


def test_mag_declination_and_magnitude():
    p = MagSection(hard_iron_gauss=(0.0, 0.0, 0.0), soft_iron_sigma=0.0, noise_gauss=0.0,
                   declination_deg=5.0, inclination_deg=60.0, field_gauss=0.5)
    tr = _trace(n=100, yaw=math.radians(30.0))
    m = simulate_mag(tr, np.arange(100), p, np.random.default_rng(6))
    assert np.linalg.norm(m, axis=1) == pytest.approx(0.5)
    # level: the horizontal field points to magnetic north = true north + declination
    heading_mag = math.degrees(math.atan2(-m[0, 1], m[0, 0]))
    assert heading_mag == pytest.approx(30.0 - 5.0, abs=1e-6)
    np.testing.assert_allclose(earth_field_ned(p)[2], 0.5 * math.sin(math.radians(60.0)))


def test_gps_latency_course_and_outage():
    tr = _trace(n=4000, vn=30.0, ve=30.0)
    p = GpsSection(rate_hz=5.0, latency_s=0.2, vel_noise_m_s=0.0)
    f = Failure(kind="gps_outage", start_s=5.0, duration_s=3.0)
    g = simulate_gps(tr, p, np.random.default_rng(7), [f])
    assert np.all(g["report_idx"] - g["meas_idx"] == 40)  # 0.2 s at 200 Hz
    np.testing.assert_allclose(np.degrees(g["course_rad"]), 45.0)
    np.testing.assert_allclose(g["ground_speed"], math.hypot(30.0, 30.0))
    t_rep = tr["t"][g["report_idx"]]
    out = (t_rep >= 5.0) & (t_rep < 8.0)
    assert np.all(g["fix_type"][out] == 1) and np.all(g["fix_type"][~out] == 3)


def test_truth_at_interpolates_headings_across_north():
    from companion.sim import truth_at

    truth = {"time_boot_s": np.array([10.0, 11.0, 12.0]), "yaw_deg": np.array([350.0, 10.0, 30.0]),
             "roll_deg": np.array([0.0, 10.0, 20.0])}
    np.testing.assert_allclose(truth_at(truth, [10.5, 11.5], "yaw_deg"), [0.0, 20.0], atol=1e-9)
    np.testing.assert_allclose(truth_at(truth, [10.25], "roll_deg"), [2.5])
    assert np.isnan(truth_at(truth, [9.0, 13.0], "roll_deg")).all()
