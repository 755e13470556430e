"""A GNSS outage in a turn at a high IMU rate: the EKF keeps the bank angle.

With the pre-filtered (delayed) accelerometer the centripetal term of eq. (17)'s
gravity measurement came from the GNSS track rate alone; in an outage it was zero,
so the accelerometer updates read the turn's centripetal force as gravity and
levelled the EKF (28° -> 10° within 0.2 s on this flight, issue H4). The χ²
innovation gate on eq. (17) (``att_accel_gate_nis``) keeps those updates out. A
centripetal term from the heading rate of eq. (22) was tried with it and dropped: it
multiplies the rate by the position EKF's dead-reckoned velocity, wrong by tens of
m/s in a long outage (review21c; ``kinematics.compensation_rates``).
"""

from __future__ import annotations

import bisect
import csv
import math

import pytest

from companion.replay import replay_log
from companion.sim import simulate


@pytest.fixture(scope="module")
def px4_turning(tmp_path_factory):
    """The reviewer's 50 Hz-plus PX4-like flight: banked ~30° from 38 s to past 60 s."""
    out = tmp_path_factory.mktemp("px4turn") / "px4.tlog"
    res = simulate("px4_highrate", duration_s=60.0, seed=3, out_path=out)
    return res.tlog_path, res.truth_path


def _roll_errors(estimates, truth, lo, hi):
    est = list(csv.DictReader(open(estimates)))
    tru = list(csv.DictReader(open(truth)))
    tt = [float(r["time_boot_s"]) for r in tru]
    t0 = float(est[0]["time_boot_s"])
    errs, truth_rolls = [], []
    for r in est:
        t = float(r["time_boot_s"])
        if lo <= t - t0 <= hi and r["ekf_roll_deg"]:
            i = min(bisect.bisect_left(tt, t), len(tt) - 1)
            truth_rolls.append(float(tru[i]["roll_deg"]))
            errs.append(abs(math.remainder(float(r["ekf_roll_deg"]) - truth_rolls[-1], 360.0)))
    return errs, truth_rolls


def test_ekf_keeps_the_bank_through_a_15_s_gnss_outage_in_a_turn(px4_turning, tmp_path):
    tlog, truth = px4_turning
    cfg = tmp_path / "nohealth.toml"
    cfg.write_text("[health]\nenabled = false\n")  # the EKF alone, no health gating
    replay_log(tlog, tmp_path / "out", ["gps:loss@40:55"], config_path=cfg)
    errs, rolls = _roll_errors(tmp_path / "out" / "estimates.csv", truth, 40.0, 60.0)
    assert len(errs) > 150
    assert min(rolls) > 12.0  # the flight is in a turn throughout the window
    # before the gate: RMS 13.1°, max 19.6° (levelled to ~10° at 45.7 s); with a
    # heading-rate centripetal term alone 5.8 / 9.3; with the eq. 17 gate 1.6 / 2.1
    assert max(errs) < 6.0, f"EKF roll error up to {max(errs):.1f}° in the outage"
    assert not summary_errors(tmp_path / "out")


def test_a_40_s_outage_does_not_feed_dead_reckoned_velocity_into_eq_17(px4_turning, tmp_path):
    """review21c: a ψ̇ × (position EKF body velocity) term in an outage grows with the
    dead-reckoning error: 20-60 s of this flight with the GPS lost from 20 s, EKF
    roll max 7.5° (RMS 2.8°) with the term, 4.7° (2.4°) without."""
    tlog, truth = px4_turning
    cfg = tmp_path / "nohealth.toml"
    cfg.write_text("[health]\nenabled = false\n")
    replay_log(tlog, tmp_path / "out", ["gps:loss@20:60"], config_path=cfg)
    errs, _ = _roll_errors(tmp_path / "out" / "estimates.csv", truth, 20.0, 60.0)
    assert len(errs) > 300
    assert max(errs) < 6.0, f"EKF roll error up to {max(errs):.1f}° in the outage"


def summary_errors(out):
    import json

    return json.loads((out / "summary.json").read_text())["component_errors"]


def _events(out):
    import json

    return [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]


@pytest.mark.parametrize("injections", [["gps:loss@40:41"], ["ahrs:loss@30", "gps:loss@40:45"]])
def test_a_timed_out_gps_is_back_in_the_ekf_when_its_data_returns(px4_turning, tmp_path,
                                                                    injections):
    """Issue H4 with the health monitor on: main held the returned GPS out of the EKF
    (failed 2 s, recovering 10 s more), the EKF's own outage error in ahrs~ekf then
    failed the GPS again ("fault returned while recovering"): EKF roll 7.9° RMS, max
    19.6°; with the AHRS lost too the virtual roll reached 51°."""
    tlog, truth = px4_turning
    out = tmp_path / "out"
    replay_log(tlog, out, injections)
    gps = [(e["time_boot_s"], e["state"], e["reason"]) for e in _events(out) if e["sensor"] == "gps"]
    states = [s for _, s, _ in gps]
    assert states == ["ok", "failed", "ok"], gps  # no probation, no re-fail
    end = float(injections[-1].split(":")[-1])
    t0 = gps[0][0] - 0.2  # the first fix comes within a GPS interval of the start
    assert gps[2][0] - t0 < end + 1.0 and "timeout" in gps[2][2]
    errs, _ = _roll_errors(out / "estimates.csv", truth, 40.0, 60.0)
    assert max(errs) < 4.0, f"EKF roll error up to {max(errs):.1f}°"
