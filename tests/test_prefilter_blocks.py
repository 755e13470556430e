"""Block processing of the pre-filter equals the per-sample path (issue 15).

The component with ``block_s`` > 0 filters blocks of B raw samples in one call and
publishes each output B - 1 samples later with that latency added to its delays;
every published value must be the per-sample output of its own sample, across a
bank switch, a rate change (re-design), a non-finite sample and a time gap.
"""

import math

import numpy as np
import pytest

from companion.core import SensorCache
from companion.prefilter import PrefilterConfig
from companion.prefilter.adaptive import AdaptivePrefilter
from companion.prefilter.component import PrefilterComponent
from companion.prefilter.frequency import SlidingSineFit, preset_frequencies
from companion.samples import ImuSample


def _flight(seed=3):
    """50 Hz with a 7 Hz vibration (adaptive banks), then 100 Hz without a gap
    (a re-design after rate_change_s), a NaN sample, a 1.5 s gap, 100 Hz again."""
    rng = np.random.default_rng(seed)
    times = list(100.0 + np.arange(600) / 50.0)  # 12 s at 50 Hz
    times += list(times[-1] + (1 + np.arange(800)) / 100.0)  # 8 s at 100 Hz
    times += list(times[-1] + 1.5 + np.arange(400) / 100.0)  # gap, 4 s at 100 Hz
    times = np.array(times) + rng.uniform(-0.001, 0.001, len(times))
    out = []
    for i, t in enumerate(times):
        ax = 0.3 * math.sin(0.6 * t) + 0.8 * math.sin(2 * math.pi * 7.0 * t) \
            + 0.05 * rng.standard_normal()
        acc = (ax, 0.1 * rng.standard_normal(), -9.81 + 0.1 * rng.standard_normal())
        if i == 1000:
            acc = (math.nan, 0.0, -9.81)
        out.append(ImuSample(time_s=float(t), log_time_s=float(t), specific_force_m_s2=acc,
                             gyro_rad_s=(0.01 * math.sin(t), 0.002 * rng.standard_normal(),
                                         0.02)))
    return out


def _run(samples, block_s):
    pre = PrefilterComponent(PrefilterConfig(block_s=block_s))
    cache = SensorCache()
    published = []
    for s in samples:
        pre.observe(s, cache)
        cache.store(s)
        f = cache.filtered_imu
        lag = pre._last_info.get("block_latency_s", 0.0) if f is not None else None
        published.append((f, lag))
    return pre, published


@pytest.fixture(scope="module")
def flight():
    samples = _flight()
    ref_pre, ref = _run(samples, 0.0)
    assert ref_pre.counters["redesigns"] >= 2 and ref_pre.counters["gaps"] == 1
    assert ref_pre.counters["non_finite"] == 1
    return samples, ref


# B = 1, 3, 7, 25 at 50 Hz; 1, 6, 14, 50 at 100 Hz
@pytest.mark.parametrize("block_s", [0.015, 0.06, 0.14, 0.5])
def test_block_outputs_equal_per_sample_outputs(flight, block_s):
    samples, ref = flight
    times = np.array([s.time_s for s in samples])
    pre, out = _run(samples, block_s)
    assert pre.counters["redesigns"] >= 2 and pre.counters["blocks"] > 0
    matched, lags_50 = 0, []
    for i, (f, lag) in enumerate(out):
        if f is None:
            continue
        assert f.time_s == times[i]  # stamped with the current sample: the EKF matches it
        j = int(np.argmin(np.abs(times - (times[i] - lag))))
        assert abs(times[i] - times[j] - lag) < 1e-9 and j <= i
        r = ref[j][0]
        assert r is not None, f"block run published sample {j}, per-sample had none"
        np.testing.assert_allclose(f.specific_force_m_s2, r.specific_force_m_s2, rtol=0, atol=1e-12)
        np.testing.assert_allclose(f.gyro_rad_s, r.gyro_rad_s, rtol=0, atol=1e-12)
        assert f.accel_delay_s == pytest.approx(r.accel_delay_s + lag, abs=1e-12)
        assert f.gyro_delay_s == pytest.approx(r.gyro_delay_s + lag, abs=1e-12)
        assert f.accel_bandwidth_hz == r.accel_bandwidth_hz
        matched += 1
        if 200 <= i < 600:  # designed (before: B = 1, raw warm-up) and still 50 Hz
            lags_50.append(i - j)
    expected_b = max(1, int(block_s * 50 + 1e-9))
    # in steady state every output is exactly B - 1 samples late
    assert lags_50 and set(lags_50) == {expected_b - 1}
    # one output per sample except while a block fills after a start, reset or re-design
    per_sample = sum(f is not None for f, _ in ref)
    lost = (pre.counters["redesigns"] + 2) * max(1, int(block_s * 100 + 1e-9))
    assert per_sample - lost <= matched <= per_sample
    if expected_b == 1:
        assert matched == per_sample and pre.counters["dropped_at_reset"] == 0


def test_one_sample_blocks_are_the_per_sample_path(flight):
    samples, ref = flight
    _, out = _run(samples, 0.0)
    assert all((a is None and b is None) or a == b for (a, _), (b, _) in zip(out, ref))


def test_whole_segment_fit_is_bit_identical_to_per_sample():
    """The long-block solve (q² passes, no (q, q, n, C, P) temporary) gives the same
    bits as the short per-sample path, and so does the whole filter."""
    fs, rng = 50.0, np.random.default_rng(1)
    t = np.arange(700) / fs
    x = np.c_[np.sin(2 * np.pi * 6 * t), rng.standard_normal(700), 9.8 + 0.2 * t]
    presets = preset_frequencies(fs)
    whole = SlidingSineFit(fs, presets, 50, 3, detrend=True).update(x)
    one = SlidingSineFit(fs, presets, 50, 3, detrend=True)
    single = [one.update(x[i:i + 1]) for i in range(len(x))]
    for name in ("sse", "sse_base", "A", "B"):
        per = np.concatenate([getattr(r, name) for r in single])
        assert np.array_equal(getattr(whole, name), per), name
    cfg = PrefilterConfig()
    a, b = AdaptivePrefilter(fs, cfg, 3, min_amplitude=0.05), AdaptivePrefilter(fs, cfg, 3, min_amplitude=0.05)
    ya = a.filter_info(x)
    yb = [b.filter_info(x[i:i + 1]) for i in range(len(x))]
    assert np.array_equal(ya.bank, np.concatenate([r.bank for r in yb]))
    np.testing.assert_allclose(ya.y, np.concatenate([r.y for r in yb]), rtol=0, atol=1e-12)


def _primed_run(samples, window):
    """prime() ``window`` samples at a time, then observe them one by one."""
    pre = PrefilterComponent(PrefilterConfig())
    cache = SensorCache()
    published = []
    for k in range(0, len(samples), window):
        chunk = samples[k:k + window]
        pre.prime(chunk, cache)
        for s in chunk:
            pre.observe(s, cache)
            cache.store(s)
            published.append(cache.filtered_imu)
    return pre, published


@pytest.mark.parametrize("window", [1, 7, 50, 10_000])
def test_primed_windows_equal_per_sample_outputs(flight, window):
    samples, ref = flight
    pre, out = _primed_run(samples, window)
    assert "lookahead_broken" not in pre.counters
    assert len(out) == len(ref)
    for f, (r, _) in zip(out, ref):
        assert (f is None) == (r is None)
        if f is None:
            continue
        assert (f.time_s, f.accel_delay_s, f.gyro_delay_s, f.accel_bandwidth_hz) == \
            (r.time_s, r.accel_delay_s, r.gyro_delay_s, r.accel_bandwidth_hz)
        np.testing.assert_allclose(f.specific_force_m_s2, r.specific_force_m_s2, rtol=0, atol=1e-12)
        np.testing.assert_allclose(f.gyro_rad_s, r.gyro_rad_s, rtol=0, atol=1e-12)


def test_broken_lookahead_promise_restarts_cleanly(flight):
    samples, _ = flight
    pre, cache = PrefilterComponent(PrefilterConfig()), SensorCache()
    for s in samples[:300]:
        pre.observe(s, cache)
        cache.store(s)
    pre.prime(samples[300:350], cache)
    pre.observe(samples[300], cache)
    cache.store(samples[300])
    pre.observe(samples[320], cache)  # not the promised samples[301]
    assert pre.counters["lookahead_broken"] == 1 and pre.counters["samples"] > 300
    for s in samples[321:500]:  # carries on as a fresh pre-filter
        pre.observe(s, cache)
        cache.store(s)
    assert cache.filtered_imu is not None and pre._last_info["mode"] == "adaptive"


def test_replay_lookahead_gives_the_same_snapshots(flight):
    """Through the whole core (EKF fuses the filtered accelerometer): the chain with
    a 1 s look-ahead yields the same snapshots, batch for batch."""
    from companion.chain import SampleChain

    samples, _ = flight
    runs = []
    for lookahead in (0.0, 1.0):
        chain = SampleChain()
        chain.look_ahead(lookahead)
        snaps = [snap for s in samples for snap in chain.push(s)] + list(chain.flush())
        runs.append(snaps)
        assert (chain.lookahead is not None) == (lookahead > 0)
    plain, ahead = runs
    # snapshots at the slow rate (10 Hz, issue 15 two rates): 24 s of flight; the bound
    # was > 500 when every IMU epoch was a snapshot
    assert len(plain) == len(ahead) > 200
    for a, b in zip(plain, ahead):
        assert a.time_s == b.time_s
        for k, v in a.values.items():
            w = b.values[k]
            assert (v is None) == (w is None), k
            if v is not None:
                assert w == pytest.approx(v, rel=1e-9, abs=1e-12), k


def test_lookahead_follows_the_primary_imu_rule_of_the_cache(flight):
    """Two IMUs, the second to arrive stamped earlier (the real 10 Hz log: RAW_IMU
    first, SCALED_IMU2 the primary, as the cache decides): the look-ahead promises the
    samples the per-sample path observes, so it never breaks (it did, and restarted
    the pre-filter at the start of every such log)."""
    samples, ref = flight
    other = [ImuSample(s.time_s + 0.004, s.log_time_s, s.specific_force_m_s2, s.gyro_rad_s, 1, "RAW_IMU")
             for s in samples]
    mixed = [x for pair in zip(other, samples) for x in pair]  # instance 1 arrives first
    pre, out = _primed_run(mixed, 50)
    assert "lookahead_broken" not in pre.counters
    plain, cache = PrefilterComponent(PrefilterConfig()), SensorCache()
    expect = []
    for s in mixed:
        plain.observe(s, cache)
        cache.store(s)
        expect.append(cache.filtered_imu)
    assert cache.primary_imu_instance == 0
    assert pre.counters["samples"] == plain.counters["samples"] == len(samples)
    for f, r in zip(out, expect):
        assert (f is None) == (r is None)
        if f is not None:
            assert (f.time_s, f.accel_delay_s) == (r.time_s, r.accel_delay_s)
