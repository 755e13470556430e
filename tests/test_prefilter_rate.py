"""Sample-rate estimate under real-link timestamp jitter (issue 13, cause 2).

Timestamps as a link delivers them: nominal sample times + scheduler jitter,
quantised to the autopilot's tick, or receive times late by an exponential amount,
plus occasional lost samples. The estimate must stay on the true rate and the
pre-filter must design its bank once.
"""

import math

import numpy as np
import pytest

from companion.core import Core
from companion.prefilter.component import PrefilterComponent
from companion.prefilter.rate import RateEstimator
from companion.samples import ImuSample


def _link_times(fs, seconds, seed, *, tick_s=0.005, jitter_frac=0.33, late_mean_s=0.008,
                loss=0.01):
    """Scheduler jitter (uniform, a third of the period) quantised to ``tick_s``, then
    exponential late delivery (receive time), then ~1 % of the samples lost."""
    rng = np.random.default_rng(seed)
    n = int(seconds * fs)
    nominal = 100.0 + np.arange(n) / fs
    t = nominal + rng.uniform(-jitter_frac, jitter_frac, n) / fs
    t = np.round(t / tick_s) * tick_s + rng.exponential(late_mean_s, n)
    t = t[rng.random(n) >= loss]
    return np.sort(t)  # the time base delivers in time order


@pytest.mark.parametrize("fs", [2.5, 10.0, 50.0, 200.0])
def test_rate_estimate_is_stable_under_link_jitter(fs):
    seconds = 300.0 if fs < 10 else 120.0
    # a tick coarser than a third of the period would make the stream non-uniform
    tick = min(0.005, 0.25 / fs)
    times = _link_times(fs, seconds, seed=int(fs * 10), tick_s=tick, late_mean_s=0.1 / fs,
                        loss=0.0)
    est = RateEstimator()
    rates = []
    for t in times:
        est.push(float(t))
        if est.rate_hz is not None:
            rates.append(est.rate_hz)
    rates = np.array(rates)
    assert len(rates) > 0.8 * len(times)
    # every estimate within 1 % of the truth (the old median estimate wandered ±12 %)
    assert np.max(np.abs(rates / fs - 1.0)) < 0.01, (rates.min(), rates.max())


@pytest.mark.parametrize("fs", [10.0, 50.0, 200.0])
def test_rate_estimate_with_lost_samples_stays_inside_the_redesign_tolerance(fs):
    """1 % of the samples lost at random: a lost sample shorter than 2.5 periods is not
    told from a late one, so the estimate may be off by a few % while it is in the
    window — inside the 10 % re-design tolerance."""
    times = _link_times(fs, 120.0, seed=11, tick_s=min(0.005, 0.25 / fs),
                        late_mean_s=0.1 / fs, loss=0.01)
    est = RateEstimator()
    rates = []
    for t in times:
        est.push(float(t))
        if est.rate_hz is not None:
            rates.append(est.rate_hz)
    assert np.max(np.abs(np.array(rates) / fs - 1.0)) < 0.1


@pytest.mark.parametrize("fs", [2.5, 10.0, 50.0, 200.0])
def test_prefilter_designs_once_on_jittered_stream(fs):
    seconds = 200.0 if fs < 10 else 60.0
    tick = min(0.005, 0.25 / fs)
    times = _link_times(fs, seconds, seed=7, tick_s=tick, late_mean_s=0.1 / fs)
    pre = PrefilterComponent()
    core = Core([pre])
    for t in times:
        core.push(ImuSample(time_s=float(t), log_time_s=float(t),
                            specific_force_m_s2=(0.1 * math.sin(t), 0.0, -9.81),
                            gyro_rad_s=(0.0, 0.01, 0.0)))
    assert pre.counters["redesigns"] == 1
    assert pre.counters["gaps"] == 0
    assert pre.rate.rate_hz == pytest.approx(fs, rel=0.1)  # 1 % of the samples lost
    snaps = [core.push(ImuSample(time_s=float(times[-1]) + (i + 1) / fs, log_time_s=0.0,
                                 specific_force_m_s2=(0.0, 0.0, -9.81),
                                 gyro_rad_s=(0.0, 0.0, 0.0))) for i in range(10)]
    diag = [s for s in snaps if s is not None][-1].diagnostics["prefilter"]
    if fs < 20.0:  # below min_rate_hz: bypass, and the diagnostic says why
        assert diag["mode"] == "bypass" and "Nyquist" in diag["bypass_reason"]
    else:
        assert diag["mode"] == "adaptive" and diag["design_rate_hz"] == pytest.approx(fs, rel=0.1)


def test_a_real_rate_change_redesigns_once_after_it_lasted():
    pre = PrefilterComponent()
    core = Core([pre])
    t = 100.0
    for fs, seconds in ((50.0, 20.0), (100.0, 20.0)):
        for _ in range(int(fs * seconds)):
            t += 1.0 / fs
            core.push(ImuSample(time_s=t, log_time_s=t, specific_force_m_s2=(0.0, 0.0, -9.81),
                                gyro_rad_s=(0.0, 0.0, 0.0)))
    assert pre.counters["redesigns"] == 2
    assert pre.rate.rate_hz == pytest.approx(100.0, rel=1e-6)


def test_fit_helpers_are_numpys_polyfit_and_median_bit_for_bit():
    """The rate fit's lean least squares and median (issue 15) return exactly
    np.polyfit's and np.median's values, so no design or output moves."""
    from companion.prefilter.rate import _line_fit, _median

    rng = np.random.default_rng(7)
    for _ in range(3000):
        n = int(rng.integers(3, 70))
        k = np.cumsum(np.where(rng.random(n) < 0.05, 2.0, 1.0))
        k -= k[-1]
        t = k * 0.005 * (1 + rng.normal(0, 0.01)) + rng.normal(0, 5e-4, n)
        if rng.random() < 0.2:
            t = np.round(t, 3)  # quantised stamps: ties in the median
        slope, icpt = np.polyfit(k, t, 1)
        assert _line_fit(k, t) == (slope, icpt)
        resid = t - (slope * k + icpt)
        assert _median(resid) == np.median(resid)
        dev = np.abs(resid - np.median(resid))
        assert _median(dev) == np.median(dev)
    with_nan = np.array([0.1, np.nan, -0.2, 0.3])
    assert np.isnan(_median(with_nan)) and np.isnan(np.median(with_nan))
