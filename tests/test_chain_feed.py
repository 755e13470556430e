"""``SampleChain.feed`` (what a replay drives, issue 15) against ``SampleChain.push``:
the same snapshots at the same points of the input, on the real 10 Hz log, plain and
with injected faults (the injection and reference-tap paths of ``_admit``)."""

from __future__ import annotations

import pytest

from companion.chain import SampleChain
from companion.inject import parse_injections
from companion.replay import open_input
from real_data import ALFA_TLOG, require


def _samples():
    source, batches, _ = open_input(require(ALFA_TLOG))
    try:
        return [s for batch in batches for s in batch]
    finally:
        source.close()


def _run(samples, injections, use_feed):
    """(snapshots, for each snapshot the number of samples taken when it came out,
    the references tapped, the chain's counters)."""
    refs = []
    chain = SampleChain(injections=parse_injections(injections), on_reference=refs.append)
    chain.look_ahead(chain.config.prefilter.replay_lookahead_s)
    snaps, taken = [], []
    if use_feed:
        for snap in chain.feed(iter(samples)):
            snaps.append(snap)
            taken.append(chain.samples_in)
    else:
        for sample in samples:
            for snap in chain.push(sample):
                snaps.append(snap)
                taken.append(chain.samples_in)
    snaps.extend(chain.flush())
    return snaps, taken, refs, chain.counters()


@pytest.mark.parametrize("injections", [[], ["ahrs:loss@60", "gps:loss@90:120", "gyro:bias=0.05@30"]])
def test_feed_gives_the_snapshots_of_push(injections):
    samples = _samples()
    a_snaps, a_taken, a_refs, a_counters = _run(samples, injections, use_feed=False)
    b_snaps, b_taken, b_refs, b_counters = _run(samples, injections, use_feed=True)
    assert len(a_snaps) == len(b_snaps) > 1000
    assert a_taken == b_taken  # each snapshot leaves at the same point of the input
    assert a_refs == b_refs and a_counters == b_counters
    if injections:
        assert a_counters["samples_dropped_by_injection"] > 0
    for a, b in zip(a_snaps, b_snaps):
        assert (a.time_s, a.log_time_s, a.labels, a.events) == (b.time_s, b.log_time_s, b.labels, b.events)
        assert a.values.keys() == b.values.keys()
        for k, v in a.values.items():  # NaN-free by construction: None or a finite float
            assert v == b.values[k], k
