"""The log's origin (the time base of ``--inject``) is the first sample's time with or
without faults: the summary's ``log_start_time_boot_s`` and the log-relative time on
source-switch lines (it came only with ``--inject``). Real ALFA log, a real replay."""

from __future__ import annotations

import logging

from companion.replay import open_input, replay_log
from real_data import ALFA_TLOG, needs


@needs(ALFA_TLOG)
def test_the_log_origin_is_set_without_faults_too(tmp_path, caplog):
    _source, batches, _stats = open_input(ALFA_TLOG)
    first = next(s for batch in batches for s in batch)
    with caplog.at_level(logging.INFO, logger="companion.replay"):
        summary = replay_log(ALFA_TLOG, tmp_path / "out", progress=False)
    assert abs(summary["log_start_time_boot_s"] - first.time_s) < 1e-3  # (rounded to 1 ms)
    switches = [r.getMessage() for r in caplog.records if r.getMessage().startswith("t=")]
    assert switches, "no source switch on this log: the test needs another"
    assert all(" (log +" in m for m in switches), switches[:3]
