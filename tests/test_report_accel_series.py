"""The report's spectrogram data re-reads the log through the replay's own source,
so a PX4 ``.ulg`` replay gets one too (it used to fail on the MAVLink-only reader)."""

from companion.replay import replay_log
from companion.report.accel_series import from_log
from companion.report.data import load_outputs

from real_data import PX4_ULG, require


def test_ulg_replay_gets_the_prefilter_series(tmp_path):
    replay_log(require(PX4_ULG), tmp_path)
    series, why_not = from_log(load_outputs(tmp_path))
    assert why_not == ""
    assert series is not None and len(series.time_s) > 1000
    assert series.raw.shape == series.filtered.shape == (len(series.time_s), 3)
    assert "px4_auavx21_handheld_sample.ulg" in series.origin
