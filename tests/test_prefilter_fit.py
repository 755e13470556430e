"""Recursive sliding sine fit (thesis ch. 4 eqs. 1-8) against direct least squares."""

import numpy as np
import pytest

from companion.prefilter.frequency import SlidingSineFit, direct_sse, preset_frequencies


def _signal(n, fs, seed=0, offset=-9.81):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    f = np.where(t < n / fs / 2, 2.3, 5.1)  # frequency change half way
    return offset + 1.5 * np.sin(2 * np.pi * f * t + 0.3) + rng.normal(0, 0.7, n)


@pytest.mark.parametrize("fs,detrend", [(43.0, False), (43.0, True), (50.0, True)])
def test_recursive_fit_equals_direct_least_squares(fs, detrend):
    N = int(fs)
    presets = preset_frequencies(fs)
    x = _signal(260, fs) + (0.8 * np.arange(260) / fs if detrend else 0.0)
    # a short restart period exercises the exact re-anchoring many times
    fit = SlidingSineFit(fs, presets, N, channels=1, restart=37, detrend=detrend)
    res = fit.update(x[:, None])
    ref = direct_sse(x, fs, presets, N, detrend=detrend)
    v = res.valid
    assert v.sum() == len(x) - N + 1 and not np.any(np.isnan(ref[v]))
    np.testing.assert_allclose(res.sse[v, 0, :], ref[v], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(np.argmin(res.sse[v, 0, :], axis=1), np.argmin(ref[v], axis=1))
    # the baseline is the SSE of the mean-only (or mean + trend) model
    base = []
    for j in range(N - 1, len(x)):
        w = x[j - N + 1:j + 1]
        D = np.column_stack([np.ones(N)] + ([np.arange(N)] if detrend else []))
        base.append(np.sum((w - D @ np.linalg.lstsq(D, w, rcond=None)[0]) ** 2))
    np.testing.assert_allclose(res.sse_base[v, 0], base, atol=1e-9)


def test_no_drift_on_a_long_stream():
    fs, N = 43.0, 43
    presets = preset_frequencies(fs)
    x = _signal(60000, fs, seed=3)
    fit = SlidingSineFit(fs, presets, N, detrend=True)
    res = fit.update(x[:, None])
    tail = x[-120:]
    ref = direct_sse(tail, fs, presets, N, detrend=True)
    np.testing.assert_allclose(res.sse[-120 + N - 1:, 0, :], ref[N - 1:], atol=1e-9)


def test_chunking_is_bit_identical():
    fs, N = 43.0, 43
    presets = preset_frequencies(fs)
    rng = np.random.default_rng(7)
    x = rng.normal(size=(700, 3)) + np.array([0.0, 1.0, -9.81])
    whole = SlidingSineFit(fs, presets, N, channels=3, restart=100, detrend=True).update(x)
    for mode in ("random", "single"):
        fit = SlidingSineFit(fs, presets, N, channels=3, restart=100, detrend=True)
        parts, i = [], 0
        while i < len(x):
            n = 1 if mode == "single" else int(rng.integers(1, 90))
            parts.append(fit.update(x[i:i + n]))
            i += n
        sse = np.concatenate([p.sse for p in parts])
        assert np.array_equal(sse, whole.sse), mode
        assert np.array_equal(np.concatenate([p.A for p in parts]), whole.A)
        assert np.array_equal(np.concatenate([p.sse_base for p in parts]), whole.sse_base)


@pytest.mark.parametrize("fs", [43.0, 100.0])
def test_clean_sinusoid_picks_its_preset(fs):
    presets = preset_frequencies(fs)
    t = np.arange(int(3 * fs)) / fs
    fit = SlidingSineFit(fs, presets, int(fs))  # the paper's model
    for f in presets[::3]:
        fit.reset()
        res = fit.update((4.0 + 0.8 * np.cos(2 * np.pi * f * t + 1.0))[:, None])
        assert presets[np.argmin(res.sse[-1, 0, :])] == f
        # the fit recovers the amplitude (origin-independent)
        i = np.argmin(res.sse[-1, 0, :])
        assert np.hypot(res.A[-1, 0, i], res.B[-1, 0, i]) == pytest.approx(0.8, rel=1e-6)


def test_presets_cover_half_hertz_to_045_fs():
    p = preset_frequencies(43.0)
    assert p[0] == 0.5 and np.allclose(np.diff(p), 0.5) and p[-1] <= 0.45 * 43.0
    assert preset_frequencies(400.0)[-1] == 20.0  # capped by max_hz
