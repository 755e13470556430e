"""Issue 15 (round 20): forms that replaced per-item paths in the health monitor
give the per-item results, on recorded inputs.

* ``TimedRing`` (the baro history) behaves as the ``deque(maxlen=200)`` it replaced,
  and its window slope (numpy's pairwise sums) equals ``checkbase.slope`` (Python's
  sequential sums) over the same samples of the real 10 Hz log to a relative 1e-9
  (the sums' order differs: equal to rounding, not bit for bit);
* a dormant ``LearnedResidual`` (the attitude vote skips its update when a pair
  vanished) is left exactly as it was by an update without a value.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from companion.health.buffers import SampleBuffers
from companion.health.checkbase import slope
from companion.health.residuals import LearnedResidual, ResidualSpec
from companion.health.checkbase import array_slope
from companion.health.timed_ring import TimedRing
from companion.replay import open_input
from companion.samples import AirDataSample
from tests.real_data import ALFA_TLOG, needs

RTOL = 1e-9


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
