"""The pre-filter chain never makes the EKF worse (issue 13, cause 2): a real JSBSim
flight at 50 Hz with a 15° coordinated turn (slow enough for the dynamics detector to
let the accelerometer aid), replayed through the whole pipeline with the pre-filter on
and off. Before the fix the filtered accelerometer lost its centripetal correction in
that turn (EKF roll 9.9° with the pre-filter against 0.7° without) and the jittered
timestamps re-designed the banks about once every 3 s."""

import math

import numpy as np
import pytest

from companion.config import config_from_mapping
from companion.chain import SampleChain
from companion.sim import simulate


@pytest.fixture(scope="module")
def turn_flight(tmp_path_factory):
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log

    out = tmp_path_factory.mktemp("turn") / "turn.tlog"
    result = simulate("turns_calm", duration_s=90.0, seed=3, out_path=out)
    source, decoder = open_log(result.tlog_path), Decoder()
    samples = [s for m, t in source for s in decoder.decode(m, t)]
    source.close()
    truth = np.genfromtxt(result.truth_path, delimiter=",", names=True, usecols=(0, 1))
    return samples, truth


def _ekf_roll(samples, enabled):
    chain = SampleChain(config_from_mapping({"prefilter": {"enabled": enabled}}))
    rows, diag = {}, {}
    for sample in samples:
        for snap in chain.push(sample):
            roll = snap.values.get("ekf_roll")
            if roll is not None:
                rows[snap.time_s] = math.degrees(roll)
            diag = snap.diagnostics.get("prefilter", diag)
    return rows, diag


def test_prefilter_on_is_not_worse_than_off_in_a_coordinated_turn(turn_flight):
    samples, truth = turn_flight
    on, diag = _ekf_roll(samples, True)
    off, _ = _ekf_roll(samples, False)
    common = sorted(set(on) & set(off))
    assert len(common) > 0.8 * len(off)
    t = np.array(common)
    ref = np.interp(t, truth["time_boot_s"], truth["roll_deg"])
    rms = {name: float(np.sqrt(np.mean((np.array([run[x] for x in common]) - ref) ** 2)))
           for name, run in (("on", on), ("off", off))}
    assert rms["off"] < 2.0  # the flight is one the EKF can follow at all
    assert rms["on"] <= rms["off"] + 0.1, rms
    assert diag["mode"] == "adaptive" and diag["counters"]["redesigns"] == 1
