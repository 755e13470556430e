"""The attitude EKF at a bounded filter rate (``[ekf] filter_rate_hz``, issue 15): IMU
samples pre-integrated between filter steps (preintegration.py), the real-time
attitude still fresh at every IMU sample, identical outputs at or below the rate."""

import math

import numpy as np
import pytest

from companion.config import ConfigError, config_from_mapping
from companion.core import Core, EpochPolicy
from companion.ekf import EkfConfig
from companion.ekf.component import EkfComponent
from companion.ekf.preintegration import FilterRateAccumulator, rotvec_from_quat
from companion.ekf.rotations import quat_conj, quat_from_rotvec, quat_mul, quat_normalize
from companion.ekf.synthetic import Segment, SensorErrors, angle_error, rms, run_component, simulate_flight
from companion.samples import GpsSample, ImuSample

NO_ERRORS = SensorErrors(gyro_noise_rad_s=0.0, accel_noise_m_s2=0.0, gps_noise_m=0.0,
                         gps_alt_noise_m=0.0, gps_vel_noise_m_s=0.0)
TURNS = [Segment(20.0, 0.0, 0.0, 25.0), Segment(20.0, 12.0, 0.0, 25.0), Segment(10.0, 0.0, 2.0, 25.0),
         Segment(20.0, -15.0, 0.0, 25.0), Segment(10.0, 0.0, 0.0, 25.0)]
NOISY = SensorErrors(gyro_bias_rad_s=(0.01, -0.005, 0.003), gyro_noise_rad_s=0.003)


def _flight(rate_hz, errors=NO_ERRORS, seed=1):
    return simulate_flight(TURNS, imu_rate_hz=rate_hz, gps_rate_hz=5.0, errors=errors, seed=seed, ramp_s=8.0)


def _jittered(flight, fraction, seed=5):
    """The same flight with every IMU time moved by up to ``fraction`` of an interval."""
    rng = np.random.default_rng(seed)
    imu = flight.imu
    dt = imu[1].time_s - imu[0].time_s
    out = []
    for s in flight.samples:
        if isinstance(s, ImuSample):
            t = s.time_s + float(rng.uniform(-fraction, fraction)) * dt
            s = ImuSample(t, t, s.specific_force_m_s2, s.gyro_rad_s, s.instance, s.source)
        out.append(s)
    return sorted(out, key=lambda s: (s.time_s, 0 if isinstance(s, GpsSample) else 1))


def _state(run):
    return np.column_stack([run.roll, run.pitch, run.yaw, run.bias])


@pytest.mark.parametrize("rate_hz, jitter", [(2.5, 0.0), (10.0, 0.3), (25.0, 0.2), (50.0, 0.0)])
def test_at_or_below_the_filter_rate_the_outputs_are_those_of_a_step_per_sample(rate_hz, jitter):
    """Every sample (or sub-step of a long interval) is a filter step of its own: the
    outputs at 50 Hz filter rate are bit for bit those of ``filter_rate_hz = 0``."""
    flight = _flight(rate_hz, NOISY)
    samples = _jittered(flight, jitter) if jitter else flight.samples
    decimated = run_component(samples, config=EkfConfig(filter_rate_hz=50.0))
    every = run_component(samples, config=EkfConfig(filter_rate_hz=0.0))
    assert np.isfinite(decimated.roll[-1])
    np.testing.assert_array_equal(_state(decimated), _state(every))


def test_a_200_hz_and_a_50_hz_feed_of_the_same_motion_agree():
    """Exact IMU and GNSS; the 200 Hz feed runs the filter at 50 Hz on pre-integrated
    samples. Each 50 Hz interval's trapezoidal rate error is ≤ dt³/12·max|ω̈|, removed
    by the aiding with a time constant T_c ≤ 5 s (as in test_ekf_rates): bound
    T_c·dt²/12·max|ω̈| plus the 50 Hz run's own error against the truth."""
    fast, slow = _flight(200.0), _flight(50.0)
    run_fast, run_slow = run_component(fast.samples), run_component(slow.samples)
    gyro = np.array([s.gyro_rad_s for s in fast.imu])
    t = np.array([s.time_s for s in fast.imu])
    wdd = np.max(np.abs(np.gradient(np.gradient(gyro, t, axis=0), t, axis=0)))
    bound_deg = math.degrees(5.0 * 0.02 ** 2 / 12.0 * wdd)
    m = run_slow.t > 25.0
    for axis in ("roll", "pitch"):
        fast_at_slow = np.interp(run_slow.t[m], run_fast.t, getattr(run_fast, axis))
        diff = np.degrees(angle_error(getattr(run_slow, axis)[m], fast_at_slow))
        own = np.degrees(angle_error(getattr(run_slow, axis)[m], slow.truth_at(axis, run_slow.t[m])))
        assert rms(diff) < bound_deg + rms(own) + 1e-3, axis
    # and the decimation itself: 200 Hz at a 50 Hz filter vs a step per sample
    every = run_component(fast.samples, config=EkfConfig(filter_rate_hz=0.0))
    mf = run_fast.t > 25.0
    for axis in ("roll", "pitch"):
        d = np.degrees(angle_error(getattr(run_fast, axis)[mf], getattr(every, axis)[mf]))
        assert np.max(np.abs(d)) < 0.01, axis
    steps = run_fast.component.attitude.ekf.revision
    assert steps < every.component.attitude.ekf.revision / 2  # it did decimate


def test_noisy_250_hz_at_the_filter_rate_is_as_accurate_as_a_step_per_sample():
    """Gyro bias and noise: the 50 Hz filter on a 250 Hz feed against the truth is
    within 0.05° RMS of the filter stepping at every sample."""
    flight = _flight(250.0, NOISY, seed=3)
    runs = {fr: run_component(flight.samples, config=EkfConfig(filter_rate_hz=fr)) for fr in (50.0, 0.0)}
    for axis in ("roll", "pitch"):
        err = {}
        for fr, run in runs.items():
            m = run.t > 25.0
            err[fr] = rms(np.degrees(angle_error(getattr(run, axis)[m], flight.truth_at(axis, run.t[m]))))
        assert err[50.0] < err[0.0] + 0.05, (axis, err)


def test_the_step_rotation_is_the_composed_rotation_coning_included():
    """A coning motion (rate vector turning about z): the step's rotation is the exact
    product of the per-sample rotations; the summed rates (the mean-rate form) miss
    the non-commuting part ½ Σ_{i<j} θ_i × θ_j."""
    acc = FilterRateAccumulator(50.0)
    q = (1.0, 0.0, 0.0, 0.0)
    acc.restart(q)
    h, w, amp = 0.004, 2.0 * math.pi * 10.0, 1.5  # 250 Hz samples of a 10 Hz cone
    thetas = []
    done = False
    while not done:
        t = (len(thetas) + 0.5) * h
        gyro = (amp * math.cos(w * t), amp * math.sin(w * t), 0.0)
        q = quat_normalize(quat_mul(q, quat_from_rotvec(gyro[0] * h, gyro[1] * h, gyro[2] * h)))
        thetas.append(np.array(gyro) * h)
        done = acc.add(gyro, h, 0.0)
    assert len(thetas) == 5
    mean, span, _ = acc.take(q, (0.0, 0.0, 0.0))
    r = np.array(mean) * span
    q_step = quat_from_rotvec(*r)
    assert np.allclose(q_step, q, atol=1e-12)
    # the summed rates miss the coning term (BCH to second order), here along z
    total = np.sum(thetas, axis=0)
    coning = 0.5 * sum(np.cross(thetas[i], thetas[j]) for i in range(5) for j in range(i + 1, 5))
    assert abs(coning[2]) > 5e-5 and np.linalg.norm(total) > 0.02
    assert np.linalg.norm(r - total - coning) < 0.05 * np.linalg.norm(coning)
    assert np.allclose(rotvec_from_quat(quat_conj(q_step)), -r, atol=1e-12)


def test_the_fast_path_gives_a_fresh_attitude_at_every_imu_sample():
    """200 Hz IMU, filter at 50 Hz, fast output at every sample: one FastOutput per IMU
    sample, each the EKF's real-time attitude of that sample (not the last step's)."""
    flight = _flight(200.0)
    ekf = EkfComponent(EkfConfig())
    core = Core([ekf], EpochPolicy(max_rate_hz=200.0, slow_rate_hz=10.0))
    outs = []
    core.on_fast = outs.append
    expected = []
    for s in flight.samples:
        core.push(s)
        if isinstance(s, ImuSample) and ekf.attitude.initialized:
            expected.append((s.time_s, ekf.attitude.attitude()[0]))
    imu_times = {t for t, _ in expected}
    fast = [(o.time_s, o.values.get("ekf_roll")) for o in outs if o.time_s in imu_times]
    assert len(fast) == len(expected) > 1000
    got = np.array([v for _, v in fast], float)
    np.testing.assert_allclose(got, [v for _, v in expected], atol=1e-12)
    # in the turn the roll changes at every sample, not once per filter step
    turning = np.array([20.0 < t < 24.0 for t, _ in fast])
    assert np.all(np.diff(got[turning]) != 0.0)


def test_filter_rate_is_validated():
    assert config_from_mapping({"ekf": {"filter_rate_hz": 100.0}}).ekf.filter_rate_hz == 100.0
    assert config_from_mapping({"ekf": {"filter_rate_hz": 0.0}}).ekf.filter_rate_hz == 0.0
    for bad in (-1.0, 0.5, 5000.0):
        with pytest.raises(ConfigError, match="filter_rate_hz"):
            config_from_mapping({"ekf": {"filter_rate_hz": bad}})
    with pytest.raises(ConfigError, match="filter_rate_hz"):
        config_from_mapping({"ekf": {"filter_rate_hz": "fast"}})
    with pytest.raises(ValueError, match="filter_rate_hz"):
        EkfConfig(filter_rate_hz=float("nan"))
