"""bench_rates' short-flight cuts (benchmarks/rates_cuts.py, issue 13) on a real flight.

* A cut taken from the log's start is the uncut log's first N s: the pipeline is
  causal, so its rows equal the uncut replay's rows with the same loss (what
  ``rates_cuts`` relies on to skip the uncut replay of ``start`` cuts).
* A cut from the middle starts mid-flight (the EKF starts in the air) and still gives
  an EKF value within a few seconds and a virtual attitude on every row after the
  AHRS loss at 30 % (9 s): the owner's short flights (30-72 s, loss 9-22 s in).
"""

import math

import numpy as np
from real_data import ALFA_2HZ_DIR, require

from benchmarks import bench_rates, rates_cuts
from companion.testing.perturb import read_frames, span

FLIGHT = "alfa_engine__2018-07-18-16-22-01.tlog"


def test_a_start_cut_gives_the_uncut_logs_rows(tmp_path):
    log = require(ALFA_2HZ_DIR / FLIGHT)
    cut = rates_cuts.cut_tlog(log, tmp_path / "start30.tlog", 30.0, "start")
    t0, t1 = span(read_frames(cut))
    assert 29.0 < t1 - t0 < 30.0
    a = bench_rates.drive(cut, tmp_path / "cut", ["ahrs:loss@9"])
    b = bench_rates.drive(log, tmp_path / "uncut", ["ahrs:loss@9"])
    n = len(a["time_boot_s"]) - 1  # the cut's last row may be made by a stream the uncut has later
    assert n > 100  # ~4 rows a second at 2.5 Hz IMU and 4 Hz GPS
    np.testing.assert_array_equal(a["time_boot_s"][:n], b["time_boot_s"][:n])
    for column in ("roll_deg", "pitch_deg", "heading_deg", "ekf_roll_deg", "ekf_yaw_deg"):
        np.testing.assert_array_equal(a[column][:n], b[column][:n], err_msg=column)
    assert list(a["heading_source"][:n]) == list(b["heading_source"][:n])


def test_a_mid_flight_cut_starts_the_ekf_and_holds_after_an_early_loss(tmp_path):
    log = require(ALFA_2HZ_DIR / FLIGHT)
    cut = rates_cuts.cut_tlog(log, tmp_path / "mid30.tlog", 30.0, "mid")
    full0, full1 = span(read_frames(log))
    cut0, _ = span(read_frames(cut))
    assert abs(cut0 - (full0 + (full1 - full0 - 30.0) / 2)) < 0.5  # centred in the flight
    cols = bench_rates.drive(cut, tmp_path / "out", ["ahrs:loss@9"])
    t = cols["time_boot_s"] - cols["time_boot_s"][0]
    first = bench_rates._first_value_s(cols)
    assert first is not None and first < 3.0, first
    after = t >= 14.0
    for q in ("roll", "pitch", "heading"):
        assert np.isfinite(cols[f"{q}_deg"][after]).mean() >= 0.95, q
    err = bench_rates._wrap_deg(cols["roll_deg"] - cols["ref_roll_deg"])[after]
    err = err[np.isfinite(err)]
    # measured 2.17° (main 32a3bf0), 2.21° (e8bef21); 2.09° on the uncut flight's same rows
    assert math.sqrt(float(np.mean(err ** 2))) < 3.5
