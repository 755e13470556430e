"""Issue 14, gyro vs AHRS rates: the gyro scale from small rate excursions
(``gyro~ahrs_rate.scale``: a scale fault that starts in level flight) and the rate
change over the stamp misalignment in σ (a 2.5 Hz sharp pitch-up is not a gyro
fault)."""

import dataclasses

import numpy as np
import pytest

from benchmarks.bench_health import alarms, decode, run as bench_run
from companion.health.checks_gyro_scale import _slope_and_error
from companion.health.checks_inertial import SkewSigma, _skew_bound
from companion.sim.runner import simulate
from companion.sim.scenario import load_scenario
from bench_flights import pattern_flight_samples


# ------------------------------------------------------ slope and its error
def test_slope_of_the_residual_on_the_rate_is_the_scale_error_and_needs_excitation():
    rng = np.random.default_rng(1)
    omega = 0.015 * np.sin(np.linspace(0.0, 6.0, 40)) + rng.normal(0, 0.004, 40)
    r = 0.5 * omega + 0.02 + rng.normal(0, 0.0045, 40)  # k = 1.5, a bias, noise
    w = np.ones(40)
    slope, se = _slope_and_error(omega, r, w, 3.0)
    assert slope == pytest.approx(0.5, abs=3 * se)
    assert 0.01 < se < 0.1
    # the same noise around a rate that hardly moves: not observable, no verdict
    flat = rng.normal(0, 0.001, 40)
    assert _slope_and_error(flat, 0.5 * flat + rng.normal(0, 0.0045, 40), w, 3.0) is None
    # one sample in a sharp rate change (r = τ·ω̇ with a large ω) tilts the plain fit;
    # weighted by its skew allowance it does not
    x2, r2 = np.append(omega, 0.25), np.append(r - 0.5 * omega, 0.08)  # no scale error
    plain, _ = _slope_and_error(x2, r2, np.ones(41), 3.0)
    w2 = 1.0 / (0.005 ** 2 + np.append(np.zeros(40), 0.1) ** 2)
    weighted, se2 = _slope_and_error(x2, r2, w2, 3.0)
    assert plain > 0.2 and abs(weighted) < 3 * se2


def test_skew_sigma_is_half_the_rate_change_at_low_rate_and_follows_the_filter():
    # 2.5 Hz: the pitch rate rose 0.38 rad/s in 0.41 s; the stamps match exactly, so
    # the allowance is |Δω|/T · T/2 = 0.19 rad/s, decaying with the residual filter
    older = (247.2, (0.0, -0.01, 0.02))
    raw = _skew_bound(247.61, (0.0, 0.368, 0.02), older, 0.0)
    assert raw == pytest.approx((0.0, 0.189, 0.0), abs=1e-9)
    s = SkewSigma(tau_s=0.6, max_gap_s=2.0)
    assert s.update(247.61, raw)[1] == pytest.approx(0.189)
    later = s.update(248.01, (0.0, 0.0, 0.0))[1]
    assert later == pytest.approx(0.189 * 0.6 / 1.0)
    # 50 Hz: a rate change of 0.02 rad/s between samples allows only 0.01 rad/s
    assert _skew_bound(1.02, (0.0, 0.02, 0.0), (1.0, (0.0, 0.0, 0.0)), 0.004)[1] == \
        pytest.approx(0.01)


# ------------------------------------------------------ JSBSim flights
def _alarms_around(samples, fault: str, onset_s: float):
    """(alarms before the onset, alarms from it on, the onset in log time) of a replay
    with ``fault`` injected at ``onset_s`` after the log's start."""
    events, t0, _ = bench_run(samples, [fault])
    onset = t0 + onset_s
    return ([e for e in alarms(events) if e.time_s < onset],
            [e for e in alarms(events) if e.time_s >= onset], onset)


@pytest.fixture(scope="module")
def flight_10hz(tmp_path_factory):
    # the bench_health --quick flight (pattern, 10 Hz, seed 700, 180 s)
    return pattern_flight_samples(tmp_path_factory.mktemp("g10"), 10.0, 700, 180.0)


def test_gyro_scale_fault_starting_in_level_flight_is_seen_before_the_next_turn(flight_10hz):
    # on main 17.8 s: the fault starts wings-level at 63.6 s and (k − 1)·ω̄ ≈ 0 until
    # the turn at ≈ 81 s; the slope on the turbulence-driven rates sees it
    before, after, onset = _alarms_around(flight_10hz, "gyro:scale=1.5@63.6", 63.6)
    assert after and after[0].sensor == "gyro", after[:1]
    assert after[0].time_s - onset <= 10.0
    assert "gyro~ahrs_rate.scale" in after[0].reason
    assert not before


def test_clean_10hz_flight_keeps_the_scale_check_quiet(flight_10hz):
    from companion.chain import SampleChain
    from companion.config import load_config

    chain = SampleChain(load_config())
    zs, events = [], []
    for sample in flight_10hz:
        for snap in chain.push(sample):
            events.extend(snap.events)
            st = snap.diagnostics.get("health_checks", {}).get("gyro~ahrs_rate.scale")
            if st is not None and st.z is not None:
                zs.append(abs(st.z))
    assert alarms(events) == []
    assert len(zs) > 300  # it runs (in level flight as in turns), not only exists
    assert max(zs) < 4.0


@pytest.fixture(scope="module")
def flight_2_5hz(tmp_path_factory):
    # the bench_health clean flight seed 711 at 2.5 Hz (IMU and ATTITUDE), 240 s
    return pattern_flight_samples(tmp_path_factory.mktemp("g2"), 2.5, 711, 240.0)


def test_2_5hz_sharp_pitch_up_is_not_a_gyro_fault(flight_2_5hz):
    # at t = 247.61 s RAW_IMU's pitch rate read 0.37 rad/s and ATTITUDE's 0.23 rad/s
    # with the same stamp (the AHRS is 0.02 s late in a 7 rad/s² transient); main made
    # the gyro suspect at 248.8 s
    events, _, duration = bench_run(flight_2_5hz)
    assert duration > 230.0
    assert [f"{e.time_s:.1f} {e.sensor}: {e.reason}" for e in alarms(events)] == []


def test_2_5hz_gyro_bias_is_still_seen_with_the_skew_allowance(flight_2_5hz):
    # the allowance is large only while the rate changes; a 0.05 rad/s bias that
    # starts in the same flight is still named within 10 s
    _, after, onset = _alarms_around(flight_2_5hz, "gyro:bias=0.05@150", 150.0)
    assert after and after[0].sensor == "gyro", after[:1]
    assert after[0].time_s - onset <= 10.0


def test_gyro_scale_check_follows_the_health_config():
    """[health] gyro_scale_check switches the check off; enter_k reaches it."""
    from companion.config import config_from_mapping
    from companion.health.component import HealthMonitor

    def names(cfg):
        monitor = HealthMonitor(config_from_mapping(cfg).health)
        return monitor, {type(c).__name__ for c in monitor.checks.checks}

    monitor, on = names({})
    assert "GyroScaleVsAhrsRate" in on
    assert monitor.checks.specs.gyro_scale.warmup_s == 5.0
    _, off = names({"health": {"gyro_scale_check": False}})
    assert "GyroScaleVsAhrsRate" not in off
    monitor, _ = names({"health": {"enter_k": 6.0}})
    assert monitor.checks.specs.gyro_scale.enter_k == 6.0


# ------------------------------------------------------ calm air (issue 14, soft18)
def test_instrumental_slope_is_not_attenuated_by_the_ahrs_rate_noise():
    """Least squares of r on a noisy AHRS rate is biased by −σ_a²/var ω; with the
    neighbouring samples as instrument the slope is the scale error."""
    from companion.health.checks_gyro_scale import _iv_slope_and_error, _pooled

    rng = np.random.default_rng(3)
    n = 400
    true = np.convolve(rng.normal(0, 0.004, n + 20), np.ones(20) / np.sqrt(20), "valid")[:n]
    x = true + rng.normal(0, 0.002, n)              # AHRS rate: truth + white noise
    r = 1.5 * true + rng.normal(0, 0.002, n) - x    # gyro − AHRS with k = 1.5
    w = np.ones(n - 2)
    ls = np.polyfit(x, r, 1)[0]
    s, se = _iv_slope_and_error(x[1:-1], 0.5 * (x[:-2] + x[2:]), r[1:-1], w, 0.7)
    assert ls < 0.5 - 6 * se  # the attenuated least-squares slope
    assert s == pytest.approx(0.5, abs=3 * se)
    # a rate that is only noise: the neighbours do not predict it, no verdict
    flat = rng.normal(0, 0.002, n)
    assert _iv_slope_and_error(flat[1:-1], 0.5 * (flat[:-2] + flat[2:]), 0.5 * flat[1:-1], w,
                               0.7) is None
    # the pooled slope: inverse-variance mean, needs two axes
    assert _pooled([0.4, 0.6, None], [0.1, 0.1, 0.0]) == pytest.approx((0.5, 0.1 / np.sqrt(2)))
    assert _pooled([0.4, None, None], [0.1, 0.0, 0.0]) == (None, 0.0)


@pytest.fixture(scope="module")
def flight_10hz_240(tmp_path_factory):
    # the bench_health full-run flight (pattern, 10 Hz, seed 700, 240 s)
    return pattern_flight_samples(tmp_path_factory.mktemp("g10l"), 10.0, 700, 240.0)


def test_gyro_scale_fault_in_calm_air_is_seen_within_8_s(flight_10hz_240):
    # bench_health's full run, gyro:scale=1.5 at 116.9 s: main 10.21 s. Over 8 s
    # after the onset the rates move by 0.003–0.012 rad/s RMS, below the least-squares
    # excitation gate; the instrumental slope reads 0.4–0.5 there
    before, after, onset = _alarms_around(flight_10hz_240, "gyro:scale=1.5@116.9", 116.9)
    assert not before
    assert after and after[0].sensor == "gyro", after[:1]
    assert "gyro~ahrs_rate.scale" in after[0].reason
    assert after[0].time_s - onset <= 8.0


@pytest.mark.parametrize("rate_hz, seed", [(50.0, 11), (2.5, 12)])
def test_steady_calm_turn_is_not_a_gyro_scale_fault(tmp_path, rate_hz, seed):
    # the ``turns_calm`` JSBSim flight of check_outputs_identical.py (50 Hz IMU, seed
    # 11, 120 s): in the steady turn the AHRS yaw rate varies only by its own noise;
    # least squares read slope −0.96 and main failed the gyro at 140.4 s (12.1σ).
    # At 2.5 Hz (seed 12) main failed it at 159.9 s the same way (roll axis)
    sc = load_scenario("turns_calm")
    sc = dataclasses.replace(sc, telemetry=dataclasses.replace(
        sc.telemetry, imu_hz=rate_hz, attitude_hz=min(rate_hz, 10.0)))
    path = tmp_path / "turns_calm.tlog"
    simulate(sc, duration_s=120.0, seed=seed, out_path=path)
    events, _, duration = bench_run(decode(path))
    assert duration > 110.0
    assert [f"{e.time_s:.1f} {e.sensor}: {e.reason}" for e in alarms(events)] == []
