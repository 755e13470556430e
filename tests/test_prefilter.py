"""AdaptivePrefilter: targets, exact per-sample delays, smooth switching, resets,
streaming == batch."""

import numpy as np
import pytest

from companion.prefilter import AdaptivePrefilter, PrefilterConfig


def _tone_gain_db(y, t, f, delay):
    """Amplitude of frequency f in y (LS fit), relative to a unit input, in dB."""
    D = np.column_stack([np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t), np.ones_like(t)])
    a, b, _ = np.linalg.lstsq(D, y, rcond=None)[0]
    return 20 * np.log10(np.hypot(a, b))


@pytest.mark.parametrize("fs,freqs", [
    (43.0, [1.5, 2.0, 3.3, 5.0, 8.0, 11.0, 14.0]),
    (100.0, [1.5, 4.2, 9.0, 25.0, 40.0]),
])
def test_slow_passes_and_vibration_is_attenuated(fs, freqs):
    t = np.arange(int(14 * fs)) / fs
    slow = np.sin(2 * np.pi * 0.2 * t)
    for fv in freqs:
        f = AdaptivePrefilter(fs)
        out = f.filter_info(slow + np.sin(2 * np.pi * fv * t))
        tail = slice(int(6 * fs), None)  # learnt and settled
        assert np.all(out.bank[tail] == out.bank[-1])
        y, tt = out.y[tail], t[tail]
        assert abs(_tone_gain_db(y, tt, 0.2, 0)) <= 1.0, fv
        assert _tone_gain_db(y, tt, fv, 0) <= -15.0, fv
        assert f.delay_s <= 0.39
        assert f.delay_s == pytest.approx(out.delay_s[-1])


def test_reported_delay_is_exact_for_every_sample_through_switches():
    """A ramp through a unit-DC-gain linear-phase FIR comes out as ramp(t - delay)
    exactly; during a cross-fade the blend's DC group delay is the weighted delay.
    Channel 0 carries a vibration that switches the shared bandwidth; channel 1 is a
    pure ramp that must come out smooth and exactly delayed."""
    fs = 43.0
    t = np.arange(int(30 * fs)) / fs
    vib = np.where((t > 5) & (t < 15), np.sin(2 * np.pi * 2.0 * t), 0.0) \
        + np.where(t >= 15, np.sin(2 * np.pi * 6.0 * t), 0.0) * (t < 22)
    ramp = 0.7 * t
    f = AdaptivePrefilter(fs, channels=2)
    out = f.filter_info(np.column_stack([vib, ramp]))
    banks = out.bank
    switches = np.flatnonzero(np.diff(banks) != 0)
    assert len(switches) >= 3  # const -> narrow -> wider -> const
    assert len(set(np.round(out.delay_s, 9))) > 5  # fades produce intermediate delays
    settled = t > 2.0  # after the steady-state start
    expected = 0.7 * (t - out.delay_s)
    np.testing.assert_allclose(out.y[settled, 1], expected[settled], atol=1e-9)
    # smooth: the ramp output's increments stay near slope/fs
    dy = np.diff(out.y[settled, 1])
    assert np.max(np.abs(dy - 0.7 / fs)) < 0.7 * (max(f.bank.delays_s) - min(f.bank.delays_s)) / 8


def test_hard_switch_would_step():
    """The smoothness check above can fail: without a fade the ramp output jumps."""
    fs = 43.0
    t = np.arange(int(12 * fs)) / fs
    vib = np.where(t > 5, np.sin(2 * np.pi * 2.0 * t), 0.0)
    f = AdaptivePrefilter(fs, PrefilterConfig(fade_s=0.0), channels=2)
    out = f.filter_info(np.column_stack([vib, 0.7 * t]))
    dy = np.diff(out.y[t > 2.0, 1])
    assert np.max(np.abs(dy - 0.7 / fs)) > 0.7 * 0.2


def test_streaming_equals_batch():
    fs = 43.0
    rng = np.random.default_rng(11)
    t = np.arange(int(25 * fs)) / fs
    x = np.column_stack([
        np.where(t > 4, 1.5 * np.sin(2 * np.pi * 2.5 * t), 0) + rng.normal(0, 0.5, len(t)),
        np.where(t > 12, np.sin(2 * np.pi * 4.0 * t), 0) + rng.normal(0, 0.5, len(t)) - 9.81,
        rng.normal(0, 0.5, len(t))])
    batch = AdaptivePrefilter(fs, channels=3).filter_info(x)
    assert len(np.unique(batch.bank)) >= 3
    for mode in ("random", "single"):
        f = AdaptivePrefilter(fs, channels=3)
        parts, i = [], 0
        while i < len(x):
            n = 1 if mode == "single" else int(rng.integers(1, 120))
            parts.append(f.filter_info(x[i:i + n]))
            i += n
        np.testing.assert_allclose(np.concatenate([p.y for p in parts]), batch.y, rtol=0, atol=1e-12)
        for name in ("bank", "delay_s", "bandwidth_hz", "periodic"):
            assert np.array_equal(np.concatenate([getattr(p, name) for p in parts]),
                                  getattr(batch, name)), (mode, name)
        assert f.delay_s == batch.delay_s[-1] and f.bandwidth_hz == batch.bandwidth_hz[-1]


def test_one_dimensional_entry_point():
    f = AdaptivePrefilter(sample_rate_hz=43.0)
    x = np.random.default_rng(1).normal(size=200)
    y = f.filter(x)
    assert y.shape == x.shape and np.all(np.isfinite(y))
    assert f.bandwidth_hz == pytest.approx(f.constant_bandwidth_hz)
    assert f.delay_s == pytest.approx(f.constant_delay_s)
    y2 = AdaptivePrefilter(43.0).filter(x[:50])
    np.testing.assert_allclose(y2, y[:50], atol=1e-12)
    assert f.filter(np.array([])).shape == (0,)  # empty chunks are fine
    with pytest.raises(ValueError):
        f.filter(np.ones((4, 2)))  # wrong channel count


def test_nan_resets_cleanly():
    fs = 43.0
    rng = np.random.default_rng(2)
    t = np.arange(int(10 * fs)) / fs
    x = 2.0 + np.sin(2 * np.pi * 3.0 * t) + rng.normal(0, 0.2, len(t))
    cut = int(6 * fs)
    x_bad = x.copy()
    x_bad[cut] = np.nan
    x_bad[cut + 5] = np.inf
    f = AdaptivePrefilter(fs)
    out = f.filter_info(x_bad)
    assert np.isnan(out.y[cut]) and np.isnan(out.y[cut + 5])
    assert out.bank[cut] == -1 and np.isnan(out.delay_s[cut])
    assert f.resets == 2
    assert out.bank[cut - 1] != f.bank.constant_index  # had adapted before the NaN
    # after the NaN the filter behaves exactly like a fresh one on the rest
    fresh = AdaptivePrefilter(fs).filter_info(x[cut + 6:])
    np.testing.assert_allclose(out.y[cut + 6:], fresh.y, atol=1e-12)
    assert np.array_equal(out.bank[cut + 6:], fresh.bank)
    # a fresh stream starts at steady state: no start-up transient
    assert abs(out.y[cut + 6] - x[cut + 6]) < 1e-12
    # reset state reports the constant bank
    g = AdaptivePrefilter(fs)
    g.filter(x[:cut])
    g.filter(np.array([np.nan]))
    assert g.delay_s == g.constant_delay_s and g.bandwidth_hz == g.constant_bandwidth_hz


def test_figure8_bandwidth_follows_within_learning_time():
    """Paper Fig. 8: 2 Hz then 3 Hz in unit-variance noise at 43 Hz."""
    fs, T = 43.0, 8.0
    rng = np.random.default_rng(4)
    t = np.arange(int(2 * T * fs)) / fs
    x = 2.0 * np.where(t < T, np.sin(2 * np.pi * 2 * t), np.sin(2 * np.pi * 3 * t)) \
        + rng.normal(size=len(t))
    f = AdaptivePrefilter(fs)
    out = f.filter_info(x)
    b2, b3 = f.bank.index_for(1.75), f.bank.index_for(2.75)
    assert b2 < b3 < f.bank.constant_index
    first = slice(int(2.0 * fs), int(T * fs))
    assert np.mean(out.bank[first] == b2) > 0.9
    after = int((T + 1.0) * fs)  # within the 1 s learning time
    assert out.bank[after] == b3
    assert np.mean(out.bank[after:] == b3) > 0.9
    assert out.bandwidth_hz[after] > out.bandwidth_hz[int(T * fs) - 1]


def test_noise_keeps_the_constant_bandwidth():
    fs = 43.0
    x = np.random.default_rng(5).normal(size=20000)
    f = AdaptivePrefilter(fs)
    out = f.filter_info(x)
    assert np.mean(out.bank == f.bank.constant_index) > 0.98


def test_small_vibration_below_min_amplitude_is_ignored():
    fs = 43.0
    t = np.arange(int(6 * fs)) / fs
    x = -9.81 + 0.01 * np.sin(2 * np.pi * 3 * t)
    f = AdaptivePrefilter(fs, min_amplitude=0.05)
    assert np.all(f.filter_info(x).bank == f.bank.constant_index)
    g = AdaptivePrefilter(fs)  # no floor: a clean tone is periodic however small
    assert g.filter_info(x).bank[-1] != g.bank.constant_index


def test_constant_path_and_low_rate_passthrough():
    fs = 43.0
    x = np.random.default_rng(6).normal(size=(400, 3))
    gyro = AdaptivePrefilter(fs, channels=3, adaptive=False)
    accel = AdaptivePrefilter(fs, channels=3)
    yg = gyro.filter(x)
    ya = accel.filter(x)  # noise: accel also on the constant bank -> same output
    np.testing.assert_allclose(yg, ya, atol=1e-12)
    assert gyro.delay_s == accel.delay_s
    slow = AdaptivePrefilter(10.0)
    assert slow.passthrough
    z = np.array([1.0, 2.0, 3.0])
    assert np.array_equal(slow.filter(z), z) and slow.delay_s == 0.0 and slow.bandwidth_hz == 5.0


def test_manoeuvre_ramp_is_not_a_vibration():
    """With the trend term a ramp keeps the constant bandwidth; the paper's pure
    eq. (2) takes it for a half-cycle 0.5 Hz vibration (documented limitation)."""
    fs = 43.0
    t = np.arange(int(6 * fs)) / fs
    x = 0.5 * t + np.random.default_rng(3).normal(0, 0.05, len(t))
    f = AdaptivePrefilter(fs)
    assert np.all(f.filter_info(x).bank == f.bank.constant_index)
    g = AdaptivePrefilter(fs, PrefilterConfig(detrend=False))
    assert g.filter_info(x).bank[-1] == 0


def test_noise_only_axis_does_not_pull_the_bandwidth_narrower():
    """Three accel axes: 3 Hz vibration on x and y, noise only on z. The shared bank
    is the 3 Hz one; z's chance fits (loose test) only hold, never narrow it."""
    fs = 50.0
    rng = np.random.default_rng(8)
    t = np.arange(int(80 * fs)) / fs
    vib = 2.0 * np.sin(2 * np.pi * 3.0 * t)
    x = np.column_stack([vib, 0.5 * vib, -9.81 + np.zeros_like(t)]) + rng.normal(0, 0.05, (len(t), 3))
    f = AdaptivePrefilter(fs, channels=3, min_amplitude=0.05)
    out = f.filter_info(x)
    want = f.bank.index_for(2.75)
    assert np.mean(out.bank[int(2 * fs):] == want) > 0.99
