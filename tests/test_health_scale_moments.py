"""Issue 15 (round 20): the gyro-scale check's running window moments
(``scale_moments.WindowMoments``) decide and fit as the per-axis numpy forms they
replaced (``_slope_and_error``, ``_instrument_is_strong``, ``_instrument`` on the
window's arrays, round 19's ``GyroScaleVsAhrsRate.evaluate``).

Tolerance: the moments are sums kept between epochs and centred at the end, the
numpy forms centre first: the same fits in another order of operations. Which axes
have a fit must be identical; slope and standard error agree to a relative 1e-9
(of the slope, or of its standard error where the slope is near 0). Measured:
≤ 3e-13 on the 50 Hz sim flight, ≤ 1.2e-14 on the real 10 Hz log.
"""

from __future__ import annotations

import numpy as np
import pytest

import companion.health.checks_gyro_scale as gs
from companion.health import scale_moments
from companion.health.scale_moments import WindowMoments
from companion.replay import replay_log
from tests.real_data import ALFA_TLOG, needs

RTOL = 1e-9
MIN_SAMPLES, K, CORR = 12, 3.0, 0.7


def _reference(win: WindowMoments, min_samples: int, k: float, c: float):
    """What round 19's evaluate computed from the same window, axis by axis."""
    rows = list(win.rows)
    t = np.array([r[0] for r in rows])
    x, y, w = (np.array([r[i] for r in rows]) for i in (1, 2, 3))
    d = t[1:] - t[:-1]
    gaps = np.maximum(d[:-1], d[1:])
    gate, near = gaps <= win.gate_s, gaps <= win.near_s
    gated = np.count_nonzero(gate) >= min_samples - 2
    with_iv = np.count_nonzero(near) >= min_samples - 2
    out = []
    for i in range(3):
        fit = gs._slope_and_error(x[:, i], y[:, i], w[:, i], k)
        if gated and fit is not None:
            fit = fit if gs._instrument_is_strong(x[:, i], w[:, i], gate, c) else None
        elif with_iv:
            fit = gs._instrument(x[:, i], y[:, i], w[:, i], near, c)
        out.append(fit)
    return out


def _compare(win, got, min_samples, k, c, seen):
    """``got`` (``win.fits``) against :func:`_reference` of the same window."""
    ref = _reference(win, min_samples, k, c)
    assert [f is None for f in got] == [f is None for f in ref]
    for a, b in zip(got, ref):
        if b is not None:
            assert a[0] == pytest.approx(b[0], rel=RTOL, abs=RTOL * b[1])
            assert a[1] == pytest.approx(b[1], rel=RTOL)
            seen["fits"] += 1
    seen["windows"] += 1
    return got


@needs(ALFA_TLOG)
def test_running_moments_fit_as_the_numpy_forms_on_the_real_log(tmp_path, monkeypatch):
    seen = {"windows": 0, "fits": 0}
    fits = WindowMoments.fits
    monkeypatch.setattr(WindowMoments, "fits", lambda self, m, k, c: _compare(
        self, fits(self, m, k, c), m, k, c, seen))
    replay_log(ALFA_TLOG, tmp_path / "out")
    assert seen["windows"] > 250 and seen["fits"] > 100


def test_running_moments_on_a_constructed_stream():
    # irregular times (gaps past the instrument's 0.25 s and the gate's 1 s, a 9 s
    # silence that empties the window), smooth and noisy rates, rebuilds
    rng = np.random.default_rng(15)
    win = WindowMoments(gate_s=1.0, near_s=0.25)
    seen = {"windows": 0, "fits": 0}
    instrumental = 0
    t = 0.0
    for step in range(3000):
        t += 9.0 if step == 1500 else float(rng.choice([0.1, 0.1, 0.1, 0.2, 0.3, 1.2]))
        smooth = 0.004 * np.sin(0.3 * step + np.arange(3))
        x = smooth + rng.normal(0.0, 2e-4 if step % 400 < 200 else 0.02, 3)
        y = 0.5 * x + rng.normal(0.0, 0.004, 3)
        w = 1.0 / (0.005 ** 2 + rng.uniform(0.0, 0.01, 3) ** 2)
        win.append(t, x.tolist(), y.tolist(), w.tolist())
        rows = win.rows
        while rows and (t - rows[0][0] > 8.0 or (len(rows) > MIN_SAMPLES and t - rows[0][0] > 4.0)):
            win.popleft()
        if len(rows) >= MIN_SAMPLES:
            got = _compare(win, win.fits(MIN_SAMPLES, K, CORR), MIN_SAMPLES, K, CORR, seen)
            instrumental += any(f is not None and gs._slope_and_error(
                np.array([r[1][i] for r in rows]), np.array([r[2][i] for r in rows]),
                np.array([r[3][i] for r in rows]), K) is None for i, f in enumerate(got))
    assert seen["windows"] > 1000 and seen["fits"] > 500 and instrumental > 50


def test_a_rate_that_did_not_vary_gets_no_fit():
    # a held AHRS rate: its centred spread is rounding; the numpy forms decided such
    # an axis by their last bits, the moments give it no fit
    win = WindowMoments(gate_s=1.0, near_s=0.25)
    rng = np.random.default_rng(2)
    for i in range(20):
        win.append(0.1 * i, [0.2, float(rng.normal(0, 0.01)), 0.0],
                   [float(rng.normal(0, 0.001)), float(rng.normal(0, 0.001)), 0.001], [1e4] * 3)
    fits = win.fits(MIN_SAMPLES, 0.0, CORR)
    assert fits[0] is None and fits[2] is None
    assert scale_moments.FLAT_SPREAD < 1e-9


def test_a_non_finite_sample_leaves_the_sums_with_it():
    """review20c F3: NaN − NaN is NaN, so the sums were NaN until the next turnover
    rebuild, ~30 samples after the NaN had left a 40-sample window."""
    rng = np.random.default_rng(0)
    win = WindowMoments(0.1, 0.2)

    def add(t, bad=False):
        x = np.array([np.sin(3 * t), np.cos(2 * t), np.sin(t)])
        y = 0.02 * x + rng.normal(size=3) * 1e-3
        if bad:
            y[0] = np.nan
        win.append(t, x, y, [1.0, 1.0, 1.0])
        while len(win) > 40:
            win.popleft()

    t = 0.0
    for _ in range(100):
        t += 0.02
        add(t)
    t += 0.02
    add(t, bad=True)
    for _ in range(41):
        t += 0.02
        add(t)
    assert not any(np.isnan(r[2][0]) for r in win.rows)
    fit = win.fits(20, 1.0, 0.3)[0]
    assert fit is not None and np.isfinite(fit[0])


def test_a_nan_air_data_time_does_not_enter_the_baro_history():
    """review20c F5: a NaN time unsorted the ring, and its bisection then found no window."""
    from companion.health.buffers import SampleBuffers
    from companion.samples import AirDataSample

    buffers = SampleBuffers()
    for i in range(20):
        buffers.add_air(AirDataSample(time_s=float(i), log_time_s=float(i), baro_alt_m=100.0 + i))
    buffers.add_air(AirDataSample(time_s=float("nan"), log_time_s=20.0, baro_alt_m=120.0))
    buffers.add_air(AirDataSample(time_s=21.0, log_time_s=21.0, baro_alt_m=121.0))
    times = [row[0] for row in buffers.baro_hist]
    assert all(np.isfinite(times)) and times[-1] == 21.0 and len(times) == 21
