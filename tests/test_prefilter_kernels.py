"""The compiled per-sample pre-filter path (prefilter/kernels.py) equals the numpy one.

The live service filters one IMU sample at a time through ``AdaptivePrefilter.filter_one``
(numba kernels); ``filter_info`` on the same sample is the numpy reference. The sine
fit is the same IEEE operations (its running sums bit-identical, so every bank
decision, delay and dominant frequency is equal); the FIR sums the taps in order where
BLAS may not, so the filtered values agree to rounding. Checked across vibration onsets
and bank switches at 50 and 200 Hz, on the gyro's constant path, and through the
component (``[prefilter] compiled = false`` vs true) across a re-design, a NaN and a gap.
Until the kernels are loaded (:mod:`companion.prefilter.compiled`) ``filter_one`` takes
the numpy path, so the service never waits for a compiler.
"""

import math

import numpy as np
import pytest

from companion.core import SensorCache
from companion.prefilter import PrefilterConfig, compiled
from companion.prefilter.adaptive import AdaptivePrefilter
from companion.prefilter.component import PrefilterComponent
from test_prefilter_blocks import _flight


@pytest.fixture(autouse=True, scope="module")
def kernels_loaded():
    compiled.load()  # what the service does in a thread at start
    assert compiled.ready()


def _signal(fs, seconds=14.0, seed=1):
    """Noise, then a 7 Hz vibration on x from 4 s, a 3.3 Hz one on z from 2 s to 8 s,
    a slow manoeuvre on y: several bank switches and cross-fades."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(fs * seconds)) / fs
    x = np.stack([0.3 * np.sin(2 * np.pi * 7.0 * t) * (t > 4.0),
                  0.4 * np.sin(0.5 * t),
                  -9.81 + 0.5 * np.sin(2 * np.pi * 3.3 * t) * ((t > 2.0) & (t < 8.0))], axis=1)
    return x + 0.05 * rng.standard_normal(x.shape)


@pytest.mark.parametrize("fs", [50.0, 200.0])
def test_compiled_step_equals_numpy_step(fs):
    x = _signal(fs)
    ref = AdaptivePrefilter(fs, PrefilterConfig(), channels=3, min_amplitude=0.05)
    fast = AdaptivePrefilter(fs, PrefilterConfig(), channels=3, min_amplitude=0.05)
    banks, periodic_samples = set(), 0
    for i in range(len(x)):
        o = ref.filter_info(x[i:i + 1])
        y, delay, bw, bank, dominant, periodic = fast.filter_one(x[i].tolist())
        np.testing.assert_allclose(y, o.y[0], rtol=0, atol=1e-12)
        assert delay == o.delay_s[0] and bw == o.bandwidth_hz[0] and bank == o.bank[0]
        assert periodic == o.periodic[0]
        assert (math.isnan(dominant) and math.isnan(o.dominant_hz[0])) or dominant == o.dominant_hz[0]
        banks.add(bank)
        periodic_samples += periodic
    # the run exercised switches (cross-fades) and the drift-guard restarts of the fit
    assert len(banks) >= 3 and periodic_samples > fs
    assert ref._fit.k == fast._fit.k and ref._fit.k > 2 * ref._fit.R
    ref._fit._ordered()
    fast._fit._ordered()
    assert np.array_equal(ref._fit._Q, fast._fit._Q)  # the running sums: bit for bit
    assert np.array_equal(ref._fit._raw, fast._fit._raw)
    assert (ref._cur, ref._old, ref._fade_pos) == (fast._cur, fast._old, fast._fade_pos)


def test_compiled_constant_path_equals_numpy():
    x = _signal(100.0, seconds=5.0)
    ref = AdaptivePrefilter(100.0, PrefilterConfig(), channels=3, adaptive=False)
    fast = AdaptivePrefilter(100.0, PrefilterConfig(), channels=3, adaptive=False)
    for i in range(len(x)):
        y_ref = ref.filter(x[i:i + 1])[0]
        y, delay, bw, bank, dominant, periodic = fast.filter_one(x[i].tolist())
        np.testing.assert_allclose(y, y_ref, rtol=0, atol=1e-12)
        assert (delay, bw, bank, periodic) == (ref.delay_s, ref.bandwidth_hz, ref._const, False)
        assert math.isnan(dominant)


def _component_run(samples, compiled):
    pre = PrefilterComponent(PrefilterConfig(compiled=compiled))
    cache = SensorCache()
    out = []
    for s in samples:
        pre.observe(s, cache)
        cache.store(s)
        out.append((cache.filtered_imu, pre._last_info if cache.filtered_imu is not None else None))
    return pre, out


def test_component_compiled_equals_numpy_through_redesign_nan_and_gap():
    samples = _flight()
    pre_ref, ref = _component_run(samples, compiled=False)
    pre_fast, fast = _component_run(samples, compiled=True)
    assert pre_ref.counters == pre_fast.counters
    assert pre_ref.counters["redesigns"] >= 2 and pre_ref.counters["gaps"] == 1
    filtered = 0
    for (a, ia), (b, ib) in zip(ref, fast):
        assert (a is None) == (b is None)
        if a is None:
            continue
        assert ia == ib  # mode, bank, dominant frequency, rates, delays
        np.testing.assert_allclose(b.specific_force_m_s2, a.specific_force_m_s2, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.gyro_rad_s, a.gyro_rad_s, rtol=0, atol=1e-12)
        assert (b.time_s, b.accel_delay_s, b.gyro_delay_s, b.accel_bandwidth_hz) == \
            (a.time_s, a.accel_delay_s, a.gyro_delay_s, a.accel_bandwidth_hz)
        filtered += ia["mode"] == "adaptive"
    assert filtered > 1000


def test_warm_up_compiles_the_signatures_the_filter_uses():
    """The service's start-up warm-up must compile exactly what filter_one calls, or the
    first live sample would still wait for a compilation."""
    from companion.prefilter import kernels

    kernels.warm_up()
    before = (list(kernels.fir_step.signatures), list(kernels.sine_fit_step.signatures))
    x = _signal(50.0, seconds=3.0)
    acc = AdaptivePrefilter(50.0, PrefilterConfig(), channels=3, min_amplitude=0.05)
    gyro = AdaptivePrefilter(50.0, PrefilterConfig(), channels=3, adaptive=False)
    for row in x:
        acc.filter_one(row.tolist())
        gyro.filter_one(row.tolist())
    assert acc._fit.k > acc._fit.N  # the compiled fit step ran
    after = (list(kernels.fir_step.signatures), list(kernels.sine_fit_step.signatures))
    assert after == before and len(before[0]) == len(before[1]) == 1


def test_numpy_path_until_the_kernels_are_loaded(monkeypatch):
    import threading

    from companion.prefilter import kernels

    calls = []
    monkeypatch.setattr(compiled, "_ready", threading.Event())  # "not loaded yet"
    monkeypatch.setattr(kernels, "fir_step", lambda *a: calls.append(a))
    x = _signal(50.0, seconds=2.0)
    ref = AdaptivePrefilter(50.0, PrefilterConfig(), channels=3, min_amplitude=0.05)
    fast = AdaptivePrefilter(50.0, PrefilterConfig(), channels=3, min_amplitude=0.05)
    for row in x:
        o = ref.filter_info(row[None])
        assert fast.filter_one(row.tolist())[0] == o.y[0].tolist()  # the same numpy path
    assert not calls
