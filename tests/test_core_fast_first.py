"""``Core.fast_first`` (the live service, issue 15): at a slow epoch the fast path's
output leaves before the slow path runs, so the slow path's cost is not in the
ATTITUDE's latency. The snapshots must be exactly those of the default order (the
fast path only reads state the slow path would have read), one output per epoch.
A real JSBSim flight at 50 Hz with the AHRS lost part-way (the virtual attitude then
comes from the EKF and the estimators, through the output predictor)."""

from __future__ import annotations

from companion.chain import SampleChain
from companion.config import config_from_mapping
from companion.inject import parse_injections
from companion.sim import simulate
from test_core_rates import _samples


def _run(samples, fast_first):
    chain = SampleChain(config_from_mapping({}), parse_injections(["ahrs:loss@12"]))
    order, fast, snaps = [], [], []

    def on_fast(out):
        fast.append(out)
        order.append(("fast", out.time_s))

    chain.core.on_fast = on_fast
    chain.core.fast_first = fast_first
    for sample in samples:
        for snap in chain.push(sample):
            snaps.append(snap)
            order.append(("snap", snap.time_s))
    return chain, snaps, fast, order


def test_fast_first_keeps_snapshots_and_emits_before_the_slow_path(tmp_path):
    flight = simulate("turns_calm", duration_s=25.0, seed=7, out_path=tmp_path / "f.tlog")
    samples = _samples(flight.tlog_path)
    ref_chain, ref_snaps, ref_fast, _ = _run(samples, False)
    chain, snaps, fast, order = _run(samples, True)
    assert len(snaps) == len(ref_snaps) > 200
    for a, b in zip(ref_snaps, snaps):
        assert (a.time_s, a.values, a.labels, a.health, a.events) == \
            (b.time_s, b.values, b.labels, b.health, b.events)
    # one output per epoch, at the same times, in both orders
    assert [f.time_s for f in fast] == [f.time_s for f in ref_fast]
    assert chain.core.epochs == ref_chain.core.epochs
    assert chain.core.fast_epochs == ref_chain.core.fast_epochs
    # each slow epoch's output is the fast path's, and it left before the snapshot
    slow_times = {s.time_s for s in snaps}
    assert not any(f.slow for f in fast)
    at = {t: i for i, t in enumerate(order) if t[0] == "fast"}
    for i, (kind, t) in enumerate(order):
        if kind == "snap" and ("fast", t) in at:
            assert at[("fast", t)] < i
    early = [f for f in fast if f.time_s in slow_times]
    assert len(early) >= 0.9 * len(snaps)
    # between slow epochs nothing changes; at slow epochs the fast path's attitude is
    # the output predictor's, within a slow period's propagation of the slow value
    ref_at = {f.time_s: f for f in ref_fast}
    for f in fast:
        r = ref_at[f.time_s]
        if f.time_s not in slow_times:
            assert f.values == r.values
        elif f.values.get("roll") is not None and r.values.get("roll") is not None:
            assert abs(f.values["roll"] - r.values["roll"]) < 0.05
