"""Reports of a real recorded flight and of a simulated one, rendered from the real
replay outputs (``companion.replay.replay_log``), content checked against summary.json."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from companion.report import render_report
from test_report import accuracy_by_column, check_report_content

from real_data import ALFA_TLOG as ALFA, require


def _replay_and_render(log_path: Path, out_dir: Path, injections):
    from companion.replay import replay_log

    replay_log(log_path, out_dir, injections=injections)
    return render_report(out_dir)


@pytest.fixture(scope="module")
def real_report(tmp_path_factory):
    require(ALFA)
    out_dir = tmp_path_factory.mktemp("alfa")
    return out_dir, _replay_and_render(ALFA, out_dir, ["ahrs:loss@60"])


def test_real_flight_report(real_report):
    out_dir, html_path = real_report
    summary = json.loads((out_dir / "summary.json").read_text())
    parser = check_report_content(out_dir, html_path)
    # every scored column with a reference gets its own error trace + histogram
    for column, entry in summary["estimators"].items():
        if entry.get("rms_deg", entry.get("rms_m_s")) is not None:
            assert column in parser.error_rows, column
    # the injected AHRS loss is listed at log start + 60 s
    inj = parser.tables["injections"][1]
    assert inj[0]["text"] == "ahrs:loss@60"
    assert float(inj[1]["data-value"]) == pytest.approx(summary["log_start_time_boot_s"] + 60.0)
    # no raw/filtered accel columns in the CSV: the spectrogram is recomputed from the log
    assert "prefilter_spectrogram.png" in parser.images
    assert "recomputed from alfa_carbonZ" in html_path.read_text()
    # the accuracy rows for Table 1 estimators present in this replay carry summary numbers
    table = accuracy_by_column(parser)
    assert float(table["roll_track_rate_deg"]["rms"]["data-value"]) == \
        summary["estimators"]["roll_track_rate_deg"]["rms_deg"]


def test_spectrogram_data_recomputed_from_the_real_log(real_report):
    """Every primary IMU sample (10 Hz over 132 s) before and after the pre-filter; at
    10 Hz the pre-filter passes samples through (below its min rate), so they agree."""
    import numpy as np

    from companion.report.accel_series import accel_series
    from companion.report.data import load_outputs

    out_dir, _ = real_report
    series, why_not = accel_series(load_outputs(out_dir))
    assert why_not == "" and series.axes == ("x", "y", "z")
    assert 1250 <= len(series.time_s) <= 1340
    assert np.all(np.diff(series.time_s) > 0)
    # level-ish flight: mean specific force z near -g (body FRD)
    assert -11.0 < float(np.mean(series.raw[:, 2])) < -8.5
    np.testing.assert_allclose(series.filtered, series.raw, atol=1e-9)


def test_real_flight_report_is_reproducible(real_report, tmp_path):
    """Same log, same numbers: a second replay gives identical rows, events and scores,
    hence the same accuracy table. (That identical CSVs give byte-identical figures
    and HTML is checked in test_report.py without a second expensive render here.)"""
    from companion.replay import replay_log
    from companion.report.data import load_outputs
    from companion.report.render import _accuracy_table

    out_dir, _ = real_report
    again = tmp_path / "again"
    replay_log(ALFA, again, injections=["ahrs:loss@60"])
    for name in ("estimates.csv", "events.jsonl"):
        assert (again / name).read_bytes() == (out_dir / name).read_bytes(), name
    first, second = (json.loads((d / "summary.json").read_text()) for d in (out_dir, again))
    for wall_clock in ("wall_time_s", "realtime_factor", "input"):
        first.pop(wall_clock), second.pop(wall_clock)
    assert first == second
    assert _accuracy_table(load_outputs(again)) == _accuracy_table(load_outputs(out_dir))


def test_simulated_flight_report(tmp_path):
    from companion import sim

    result = sim.simulate("pattern", duration_s=40.0, seed=3, out_path=tmp_path / "sim.tlog")
    out_dir = tmp_path / "out"
    html_path = _replay_and_render(Path(result.tlog_path), out_dir, ["ahrs:loss@20"])
    summary = json.loads((out_dir / "summary.json").read_text())
    parser = check_report_content(out_dir, html_path)
    assert len(summary["estimators"]) >= 3
    events = [json.loads(line) for line in (out_dir / "events.jsonl").read_text().splitlines() if line]
    assert events, "the simulated flight with an AHRS loss produced no health events"
    shown = [(r[1]["text"], r[2]["text"]) for r in parser.tables["events"][1:]]
    assert sorted(shown) == sorted((e["sensor"], e["state"]) for e in events)
