"""``Core.fast_first`` (the live service, issue 15): a slow epoch's FastOutput (the
ATTITUDE) leaves as soon as the components that write it have run their epoch, before
the health monitor's, so the health monitor's cost is not in its latency. Every
FastOutput and every snapshot must be exactly those of the default order. A real
JSBSim flight at 50 Hz with the AHRS lost part-way (the virtual attitude then comes
from the EKF and the estimators), and the real 10 Hz log (every epoch slow)."""

from __future__ import annotations

from companion.chain import SampleChain
from companion.config import config_from_mapping
from companion.inject import parse_injections
from companion.sim import simulate
from test_core_rates import _samples


def _run(samples, fast_first, inject="ahrs:loss@12"):
    chain = SampleChain(config_from_mapping({}), parse_injections([inject]))
    core = chain.core
    order, fast, snaps = [], [], []
    health = next(c for c in core.components if c.name == "health")
    health_epoch = health.epoch

    def logged_epoch(frame):
        order.append(("health", frame.time_s))
        health_epoch(frame)

    health.epoch = logged_epoch

    def on_fast(out):
        fast.append(out)
        order.append(("fast", out.time_s))

    core.on_fast = on_fast
    core.fast_first = fast_first
    for sample in samples:
        snaps.extend(chain.push(sample))
    return chain, snaps, fast, order


def _check(samples, inject):
    ref_chain, ref_snaps, ref_fast, ref_order = _run(samples, False, inject)
    chain, snaps, fast, order = _run(samples, True, inject)
    assert len(snaps) == len(ref_snaps) > 100
    for a, b in zip(ref_snaps, snaps):
        assert (a.time_s, a.values, a.labels, a.health, a.events) == \
            (b.time_s, b.values, b.labels, b.health, b.events)
    assert [(f.time_s, f.values, f.slow) for f in fast] == \
        [(f.time_s, f.values, f.slow) for f in ref_fast]
    assert (chain.core.epochs, chain.core.fast_epochs) == (ref_chain.core.epochs,
                                                           ref_chain.core.fast_epochs)
    # the slow epochs' outputs: after the health epoch by default, before it here
    slow = {f.time_s for f in fast if f.slow}
    assert len(slow) == len(snaps)
    for seq, first in ((ref_order, "health"), (order, "fast")):
        pos = {event: i for i, event in enumerate(seq)}
        for t in slow:
            assert pos[(first, t)] < pos[("health" if first == "fast" else "fast", t)]


def test_fast_first_on_a_simulated_50_hz_flight(tmp_path):
    flight = simulate("turns_calm", duration_s=25.0, seed=7, out_path=tmp_path / "f.tlog")
    _check(_samples(flight.tlog_path), "ahrs:loss@12")


def test_fast_first_on_the_real_10_hz_log():
    from real_data import ALFA_TLOG, require

    samples = _samples(require(ALFA_TLOG))
    _check(samples[:6000], "ahrs:loss@60")


def test_fast_before_slow_does_not_flip_at_a_20_hz_imu_stamped_in_ms():
    # a 20 Hz IMU sits at the default limit (2 × the 10 Hz slow rate): its smoothed
    # period, from ms-rounded, jittered stamps, crossed it on every other sample and
    # the slow epochs' ATTITUDE alternated between the fast path's value and the slow
    # epoch's own (review18); with hysteresis it settles once
    import random

    from companion.samples import ImuSample

    chain = SampleChain(config_from_mapping({}))
    core = chain.core
    core.on_fast = lambda out: None
    core.fast_before_slow = True
    rng = random.Random(3)
    states = []
    for i in range(2000):
        t = round(100.0 + 0.05 * i + rng.uniform(-0.0005, 0.0005), 3)
        chain.push(ImuSample(t, t, (0.0, 0.0, -9.81), (0.0, 0.0, 0.0)))
        states.append(core.fast_before_slow_active())
    flips = sum(a != b for a, b in zip(states, states[1:]))
    assert flips <= 1, flips
    assert states[-1]  # at 20 Hz it is on (README: "≥ 20 Hz")
