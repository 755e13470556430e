"""Issue 15 (round 20): array forms that replaced per-item paths in the health
monitor give the per-item results to rounding, on recorded inputs.

* ``scale_fits.window_fits`` (the gyro-scale check's three axes in one array
  computation) against the per-axis ``_slope_and_error`` / ``_instrument_is_strong``
  / ``_instrument`` on every window the check fits in a replay of the real 10 Hz
  log, and on constructed windows for the branches that log does not reach;
* ``TimedRing`` (the baro history) behaves as the ``deque(maxlen=200)`` it replaced,
  and its window slope equals ``checkbase.slope`` over the same samples.

Tolerance: the array forms sum in another order (row sums, numpy's pairwise
sums), so values agree to a relative 1e-9 (measured: ≤ 5e-14 on the real log,
≤ 4e-12 on the 50 Hz sim flight, where slopes near zero lose relative digits), a
slope also to 1e-9 of its standard error (an axis with a constant rate has a
slope of rounding noise); which axes have a fit must be the same.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

import companion.health.checks_gyro_scale as gs
from companion.health.buffers import SampleBuffers
from companion.health.checkbase import slope
from companion.health.scale_fits import window_fits
from companion.health.timed_ring import TimedRing, slope as array_slope
from companion.replay import open_input, replay_log
from companion.samples import AirDataSample
from tests.real_data import ALFA_TLOG, needs

RTOL = 1e-9


def _per_axis(x, r, w, gate, near, min_excitation, min_correlation):
    """What ``GyroScaleVsAhrsRate.evaluate`` decided axis by axis before (round 19)."""
    out = []
    for i in range(3):
        fit = gs._slope_and_error(x[:, i], r[:, i], w[:, i], min_excitation)
        if gate is not None and fit is not None:
            fit = fit if gs._instrument_is_strong(x[:, i], w[:, i], gate, min_correlation) \
                else None
        elif near is not None:
            fit = gs._instrument(x[:, i], r[:, i], w[:, i], near, min_correlation)
        out.append(fit)
    return out


def _assert_same(array_form, per_axis):
    assert [f is None for f in array_form] == [f is None for f in per_axis]
    for a, b in zip(array_form, per_axis):
        if a is not None:
            # the slope to RTOL of itself or of its standard error (an axis whose
            # rate barely varies has a slope of rounding noise and a huge error)
            assert a[0] == pytest.approx(b[0], rel=RTOL, abs=RTOL * b[1])
            assert a[1] == pytest.approx(b[1], rel=RTOL)


@needs(ALFA_TLOG)
def test_gyro_scale_array_fits_equal_the_per_axis_fits_on_the_real_log(tmp_path, monkeypatch):
    seen = {"windows": 0, "fits": 0}

    def checked(x, r, w, gate, near, k, c):
        out = window_fits(x, r, w, gate, near, k, c)
        ref = _per_axis(x, r, w, gate, near, k, c)
        _assert_same(out, ref)
        seen["windows"] += 1
        seen["fits"] += sum(f is not None for f in out)
        return out

    monkeypatch.setattr(gs, "window_fits", checked)
    replay_log(ALFA_TLOG, tmp_path / "out")
    # a window per AHRS sample once 12 are held; the instrumental branch (calm air,
    # 50 Hz) is not reached on this log: the constructed windows below cover it
    assert seen["windows"] > 250 and seen["fits"] > 100


def test_gyro_scale_array_fits_on_constructed_windows():
    rng = np.random.default_rng(20)
    cases = instrumental = 0
    for n in (12, 13, 40, 97):
        for trial in range(60):
            x = rng.normal(0.0, 10.0 ** rng.uniform(-3, -0.5), (n, 3))
            if trial % 2 == 1:  # a smooth rate of the residual noise's size: least
                # squares fails its excitation test, the neighbours' instrument holds
                phase = np.arange(n)[:, None] * rng.uniform(0.05, 0.3) + rng.uniform(0, 6, 3)
                x = 0.004 * np.sin(phase) + rng.normal(0.0, 2e-4, (n, 3))
            if trial % 5 == 0:
                x[:, 1] = 0.2  # an axis with no spread at all
            r = rng.uniform(-0.6, 0.6) * x + rng.normal(0.0, 10.0 ** rng.uniform(-4, -2), (n, 3))
            if trial % 2 == 1:
                r = 0.5 * x + rng.normal(0.0, 0.004, (n, 3))
            if trial % 3 == 0:  # a rate the neighbours do not predict (AHRS noise)
                r = -x + rng.normal(0.0, 1e-4, (n, 3))
            w = 1.0 / (0.005 ** 2 + rng.uniform(0.0, 0.01, (n, 3)) ** 2)
            mask = rng.random(n - 2) < rng.choice([1.0, 0.8, 0.3])
            for gate, near in ((None, None), (mask, None), (mask, mask), (np.ones(n - 2, bool),
                                                                           mask & (rng.random(n - 2) < 0.7))):
                for k in (0.0, 3.0):
                    # the check passes a mask only with >= min_samples - 2 = 10 rows
                    if any(m is not None and np.count_nonzero(m) < 10 for m in (gate, near)):
                        continue
                    ref = _per_axis(x, r, w, gate, near, k, 0.7)
                    _assert_same(window_fits(x, r, w, gate, near, k, 0.7), ref)
                    cases += 1
                    instrumental += near is not None and any(
                        f is not None and gs._slope_and_error(x[:, i], r[:, i], w[:, i], k) is None
                        for i, f in enumerate(ref))
    assert cases > 1000 and instrumental > 50


def test_timed_ring_is_the_deque_it_replaced():
    ring, ref = TimedRing(200, capacity=256), deque(maxlen=200)
    rng = np.random.default_rng(3)
    t = 0.0
    for i in range(1500):
        t += float(rng.uniform(0.001, 0.05))
        item = (t, float(rng.normal(100.0, 5.0)))
        ring.append(item)
        ref.append(item)
        if i % 97 == 0:
            assert list(ring) == list(ref) and list(reversed(ring)) == list(reversed(ref))
            assert ring[-1] == ref[-1] and ring[0] == ref[0] and len(ring) == len(ref)
            t0, t1 = t - float(rng.uniform(0.0, 3.0)), t - float(rng.uniform(0.0, 0.2))
            times, values = ring.window(t0, t1)
            inside = [x for x in ref if t0 <= x[0] <= t1]
            assert list(zip(times.tolist(), values.tolist())) == inside
        if i == 1000:
            ring.clear()
            ref.clear()
            assert not ring and len(ring) == 0
    with pytest.raises(IndexError):
        TimedRing(5)[-1]


@needs(ALFA_TLOG)
def test_baro_window_slope_equals_the_list_slope_on_the_real_log():
    buf = SampleBuffers()
    source, batches, _ = open_input(ALFA_TLOG)
    windows = 0
    try:
        for s in (s for batch in batches for s in batch):
            if not isinstance(s, AirDataSample):
                continue
            buf.add_air(s)
            if len(buf.baro_hist) < 4:
                continue
            t1 = buf.baro_hist[-1][0]
            times, values = buf.baro_hist.window(t1 - 3.0, t1)
            listed = [x for x in buf.baro_hist if t1 - 3.0 <= x[0] <= t1]
            assert len(times) == len(listed)
            if times[-1] - times[0] < 1.8:
                continue
            windows += 1
            plain = slope([x[0] for x in listed], [x[1] for x in listed])
            assert array_slope(times, values) == pytest.approx(plain, rel=RTOL, abs=1e-12)
    finally:
        source.close()
    assert windows > 500


def test_a_dormant_residual_is_unchanged_by_an_update_without_a_value():
    # the vote skips the update of a vanished pair whose residuals are all dormant
    from companion.health.residuals import LearnedResidual, ResidualSpec

    r = LearnedResidual("ahrs~roll_gravity.roll", ResidualSpec(warmup_s=1.0))
    assert r.dormant  # new: never fed
    states = []
    for i in range(60):
        t = 0.1 * i
        r.update(t, 0.01 * (i % 7) if i < 30 else None)
        states.append(r.dormant)
        if r.dormant:
            before = dict(vars(r))
            assert r.update(t + 0.05, None) is r._idle[0]
            assert vars(r) == before
    # fed: not dormant; without values: still not while the filter is remembered
    # (2 s), dormant once the gap restarted it
    assert not any(states[:50]) and all(states[51:])
