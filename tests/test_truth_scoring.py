"""Replay of a simulated flight is also scored against its ground truth."""

import csv
import math

import pytest

from companion.replay import replay_log
from companion.sim import simulate
from companion.sim.truth import read_truth_csv, truth_at


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "flight.tlog"
    simulate("pattern", duration_s=60, seed=3, out_path=out)
    return out


def test_truth_scores_match_a_hand_computation(flight, tmp_path):
    summary = replay_log(flight, tmp_path / "o", injections=["ahrs:loss@30"])
    scores = summary["estimators_vs_truth"]
    assert summary["truth"].endswith("flight.truth.csv")
    roll = scores["roll_deg"]
    assert set(roll) >= {"flight", "during ahrs:loss@30", "unit", "truth"}
    # recompute the whole-flight RMS of the virtual roll by hand
    truth = read_truth_csv(flight.with_suffix(".truth.csv"))
    with open(tmp_path / "o" / "estimates.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    t = [float(r["time_boot_s"]) for r in rows if r["roll_deg"]]
    v = [float(r["roll_deg"]) for r in rows if r["roll_deg"]]
    ref = truth_at(truth, t, "roll_deg")
    errs = [((a - b + 180) % 360 - 180) for a, b in zip(v, ref) if math.isfinite(b)]
    rms = math.sqrt(sum(e * e for e in errs) / len(errs))
    assert roll["flight"]["rms"] == pytest.approx(rms, abs=1e-3)
    assert roll["flight"]["scored_rows"] == len(errs)
    # the virtual roll is still a usable attitude while the AHRS is lost
    assert roll["during ahrs:loss@30"]["availability"] > 0.95
    assert roll["during ahrs:loss@30"]["rms"] < 6.0
    assert scores["groundspeed_m_s"]["unit"] == "m_s"


def test_no_truth_no_truth_section(tmp_path):
    from tlog import level_flight

    path = level_flight(tmp_path / "f.tlog", seconds=3)
    assert "estimators_vs_truth" not in replay_log(path, tmp_path / "o")
