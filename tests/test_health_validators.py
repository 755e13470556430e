"""Per-signal validators, state machine hysteresis and bitmask (fake timestamps)."""

import math

import numpy as np
import pytest

from companion.health import bitmask
from companion.health.residuals import LearnedResidual, ResidualSpec
from companion.health.state import Finding, SensorStateMachine, StateTiming
from companion.health.validators import (HIGH_ERRDENSITY, HIGH_NOISE, NO_DATA, NON_FINITE,
                                         OUT_OF_RANGE, STALE, TIMEOUT, SignalValidator,
                                         ValidatorSpec)
from companion.health_types import SENSORS, HealthState, SensorHealth


def feed(v, t0, n, rate, fn):
    t = t0
    for k in range(n):
        t = t0 + k / rate
        v.put(t, fn(k))
    return t


def test_no_data_then_timeout_adapts_to_rate():
    v = SignalValidator("x", ValidatorSpec(timeout_factor=3.0, min_timeout_s=0.3, max_timeout_s=1.2))
    assert v.check(0.0).flags == (NO_DATA,) and v.check(0.0).confidence == 0.0
    rng = np.random.default_rng(0)
    t = feed(v, 0.0, 50, 10.0, lambda k: (rng.normal(),))
    assert v.check(t + 0.2).flags == ()
    assert TIMEOUT in v.check(t + 0.4).flags  # 3 x 0.1 s
    slow = SignalValidator("y", ValidatorSpec(timeout_factor=3.0, min_timeout_s=0.3, max_timeout_s=1.2))
    t = feed(slow, 0.0, 20, 2.5, lambda k: (rng.normal(),))
    assert TIMEOUT not in slow.check(t + 0.9).flags  # one lost 2.5 Hz frame is no timeout
    assert TIMEOUT in slow.check(t + 1.3).flags
    assert slow.check(t + 1.3).confidence == 0.0


def test_stuck_needs_repeats_and_hold_time_and_is_gated_at_rest():
    spec = ValidatorSpec(stuck_repeats=3, stuck_min_s=0.3, stuck_min_abs=3.0)
    v = SignalValidator("airspeed", spec)
    rng = np.random.default_rng(1)
    t = feed(v, 0.0, 30, 10.0, lambda k: (20.0 + rng.normal(0, 0.1),))
    assert STALE not in v.check(t).flags
    for k in range(1, 3):
        v.put(t + k * 0.1, (21.0,))
    assert STALE not in v.check(t + 0.2).flags  # only one repeat so far
    for k in range(3, 6):
        v.put(t + k * 0.1, (21.0,))
    assert STALE in v.check(t + 0.5).flags
    assert v.check(t + 0.5).confidence == 0.0
    v.put(t + 0.6, (21.3,))
    assert STALE not in v.check(t + 0.6).flags
    rest = SignalValidator("airspeed", spec)
    t = feed(rest, 0.0, 30, 10.0, lambda k: (0.0,))  # a resting zero is not stuck
    assert STALE not in rest.check(t).flags
    gated = SignalValidator("gps", ValidatorSpec())
    for k in range(20):
        gated.put(k * 0.2, (1.0, 2.0), stuck_gate=False)  # GPS at rest
    assert STALE not in gated.check(3.8).flags


def test_non_finite_and_out_of_range_need_a_run_single_bad_raises_density():
    v = SignalValidator("accel", ValidatorSpec(low=-160, high=160, bad_run=2, errdensity_window=20))
    rng = np.random.default_rng(2)
    t = feed(v, 0.0, 30, 10.0, lambda k: tuple(rng.normal(0, 0.2, 3)))
    v.put(t + 0.1, (math.nan, 0.0, 0.0))
    r = v.check(t + 0.1)
    assert NON_FINITE not in r.flags and r.confidence == pytest.approx(1 - 1 / 20)
    v.put(t + 0.2, (None, 0.0, 0.0))
    assert NON_FINITE in v.check(t + 0.2).flags
    v.put(t + 0.3, (0.0, 500.0, 0.0))
    v.put(t + 0.4, (0.0, 500.0, 0.0))
    assert OUT_OF_RANGE in v.check(t + 0.4).flags
    norm = SignalValidator("mag", ValidatorSpec(norm_low=0.05, norm_high=2.0))
    norm.put(0.0, (0.0, 0.0, 0.01))
    norm.put(0.1, (0.0, 0.0, 0.01))
    assert OUT_OF_RANGE in norm.check(0.1).flags


def test_error_density_flag_and_recovery():
    v = SignalValidator("x", ValidatorSpec(errdensity_window=20, bad_run=100))
    t = 0.0
    for k in range(200):  # every other sample bad: density climbs
        t = k * 0.1
        v.put(t, (math.nan,) if k % 3 else (float(k),))
    r = v.check(t)
    assert HIGH_ERRDENSITY in r.flags and r.confidence <= 0.5
    for k in range(200, 240):
        t = k * 0.1
        v.put(t, (float(k),))
    assert HIGH_ERRDENSITY not in v.check(t).flags


def test_noise_flag_from_learned_baseline_not_from_manoeuvres():
    v = SignalValidator("gyro", ValidatorSpec(noise_ratio=4.0, noise_floor=0.0, noise_warmup_s=10.0))
    rng = np.random.default_rng(3)
    # 60 s of a smooth manoeuvre (turns: rate swings by 0.3 rad/s) plus small noise
    t = feed(v, 0.0, 600, 10.0, lambda k: (0.3 * math.sin(2 * math.pi * k / 200) + rng.normal(0, 0.003),))
    assert HIGH_NOISE not in v.check(t).flags
    t = feed(v, t + 0.1, 30, 10.0, lambda k: (rng.normal(0, 0.05),))
    r = v.check(t)
    assert HIGH_NOISE in r.flags and r.noise_rms > 4 * r.noise_baseline
    assert 0.0 < r.confidence < 1.0


def _toggles(exit_k, seed=4):
    spec = ResidualSpec(enter_k=5.0, exit_k=exit_k, sigma_floor=1.0, warmup_s=5.0, filter_tau_s=0.0)
    r = LearnedResidual("x", spec)
    rng = np.random.default_rng(seed)
    for k in range(100):
        r.update(k * 0.1, rng.normal(0, 0.3))
    assert not r.active
    toggles, last = 0, False
    for k in range(100, 400):  # noise straddling the enter threshold
        st = r.update(k * 0.1, 5.0 + rng.normal(0, 0.5), learn=False)
        toggles += st.active != last
        last = st.active
    return toggles, last, r


def test_residual_hysteresis_no_flapping_at_threshold():
    toggles, last, r = _toggles(exit_k=3.0)
    assert toggles == 1 and last  # entered once, never cleared (stays above exit_k)
    for k in range(400, 420):
        st = r.update(k * 0.1, 0.0, learn=False)
    assert not st.active
    no_band, _, _ = _toggles(exit_k=4.999)  # the same noise without a hysteresis band
    assert no_band > 50


def test_state_machine_fast_fall_slow_recovery_and_no_flapping():
    timing = StateTiming(suspect_after_s=0.5, fail_after_s=3.0, clear_after_s=2.0, recover_after_s=10.0)
    m = SensorStateMachine("airspeed", timing)
    assert m.step(0.0, True, []) == (HealthState.OK, "data received and valid")
    hard = [Finding("stuck", True, "airspeed stuck")]
    assert m.step(0.1, True, hard)[0] is HealthState.FAILED  # at once
    t, states = 0.1, []
    for k in range(1, 200):  # the finding flickers: on one epoch in three
        t = 0.1 + k * 0.1
        ch = m.step(t, True, hard if k % 3 == 0 else [])
        if ch:
            states.append(ch[0])
    assert states == []  # never clean for 2 s, so it never even starts recovering
    for k in range(1, 25):
        ch = m.step(t + k * 0.1, True, [])
        if ch:
            states.append(ch)
    assert [s for s, _ in states] == [HealthState.RECOVERING]
    assert "no fault seen" in states[0][1]
    t2 = t + 2.4
    ch = m.step(t2 + 0.1, True, [Finding("inconsistent", False, "residual")])
    assert ch[0] is HealthState.FAILED and "while recovering" in ch[1]
    soft = SensorStateMachine("baro", timing)
    soft.step(0.0, True, [])
    f = [Finding("inconsistent", False, "baro~gps_alt 6σ")]
    assert soft.step(0.1, True, f) is None  # soft needs persistence
    assert soft.step(0.7, True, f)[0] is HealthState.SUSPECT
    assert soft.step(3.2, True, f)[0] is HealthState.FAILED
    assert soft.state.usable is False


def test_bitmask_roundtrip_and_masks():
    health = {s: SensorHealth(s, HealthState.OK) for s in SENSORS}
    health["airspeed"] = SensorHealth("airspeed", HealthState.FAILED)
    health["mag"] = SensorHealth("mag", HealthState.SUSPECT)
    health["gps"] = SensorHealth("gps", HealthState.RECOVERING)
    health["baro"] = SensorHealth("baro", HealthState.UNKNOWN)
    m = bitmask.encode(health)
    i = SENSORS.index
    assert m["health_failed_mask"] == (1 << i("airspeed")) | (1 << i("gps"))
    assert m["health_suspect_mask"] == 1 << i("mag")
    assert not m["health_present_mask"] & (1 << i("baro"))
    back = bitmask.decode(m["health_bitmask"])
    assert back["airspeed"] is HealthState.FAILED and back["gps"] is HealthState.RECOVERING
    assert back["mag"] is HealthState.SUSPECT and back["imu"] is HealthState.OK
    assert m["health_bitmask"] < 2 ** 16


def test_timeout_follows_a_slow_jittered_stream_and_still_fires():
    rng = np.random.default_rng(4)
    v = SignalValidator("gps:GPS_RAW_INT", ValidatorSpec(timeout_factor=3.0, min_timeout_s=0.35,
                                                        max_timeout_s=1.0))
    t = 100.0
    for _ in range(60):  # ~1 Hz with gaps of 0.8-1.3 s (a copter's low-rate link)
        v.put(t, (1.0 + rng.normal(0, 0.1),))
        t += rng.uniform(0.8, 1.3)
    last = v.last_time_s
    assert 1.3 < v.timeout_s() <= 5.0
    assert TIMEOUT not in v.check(last + 1.3).flags  # a normal gap of this stream
    assert TIMEOUT in v.check(last + 5.0).flags  # a real loss


def test_a_fast_stream_keeps_its_short_timeout():
    v = SignalValidator("imu", ValidatorSpec(timeout_factor=3.0, min_timeout_s=0.35,
                                             max_timeout_s=1.0))
    for k in range(100):
        v.put(100.0 + 0.1 * k, (float(k % 7),))
    assert v.timeout_s() == pytest.approx(0.35)


def test_repeated_failures_double_the_recovery_time():
    m = SensorStateMachine("baro", StateTiming(recover_after_s=10.0, clear_after_s=2.0))
    bad = [Finding("stuck", True, "baro stuck")]
    states = {}
    t = 0.0
    while t <= 80.0:
        fault = t < 0.5 or 20.0 <= t < 20.5
        change = m.step(t, True, bad if fault else [])
        if change is not None:
            states.setdefault(change[0].value, []).append(round(t, 1))
        t = round(t + 0.1, 1)
    assert states["failed"] == [0.0, 20.0]
    assert m.flaps == 1
    assert states["ok"][0] == pytest.approx(12.5, abs=0.2)  # first recovery: 2 + 10 s
    assert states["ok"][1] == pytest.approx(20.5 + 2 + 20, abs=0.2)  # then 2 + 20 s


def test_absent_sensor_is_in_the_absent_mask_only():
    health = {s: SensorHealth(s, HealthState.OK) for s in SENSORS}
    health["mag"] = SensorHealth("mag", HealthState.ABSENT)
    health["baro"] = SensorHealth("baro", HealthState.FAILED)
    m = bitmask.encode(health)
    mag, baro = SENSORS.index("mag"), SENSORS.index("baro")
    assert m["health_absent_mask"] == 1 << mag
    assert m["health_failed_mask"] == 1 << baro  # absent is never "failed"
    assert not m["health_present_mask"] & (1 << mag)
    assert (m["health_bitmask"] >> (2 * mag)) & 3 == 0  # 2-bit codes keep their meaning
    assert bitmask.decode(m["health_bitmask"])["baro"] is HealthState.FAILED
    assert not HealthState.ABSENT.usable
