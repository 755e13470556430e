"""``companion.batch.run_batch``: many logs in parallel, a corrupt or crashing one is
flagged in the index, not fatal."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from companion.batch import expand_inputs, index_row, output_dirs, run_batch, write_index

from real_data import ALFA_TLOG as ALFA, needs


def crash_on_bomb(log_path, out_dir, injections, config_path, report):
    """Test worker (importable by spawned processes): dies hard on 'bomb' logs."""
    if "bomb" in Path(log_path).name:
        os._exit(3)  # like a segfault or the OOM killer: no exception, the process is gone
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    (Path(out_dir) / "summary.json").write_text(json.dumps(
        {"messages_read": 10, "bad_frames": 0, "rows": 5, "flight_duration_s": 1.0,
         "injections": list(injections), "estimators": {"roll_deg": {"rms_deg": 1.5}}}))
    return {"log": log_path, "out_dir": out_dir, "status": "ok", "error": ""}


@needs(ALFA)
def test_mixed_batch_flags_corrupt_logs(tmp_path):
    logs = tmp_path / "logs"
    logs.mkdir()
    shutil.copy(ALFA, logs / "good.tlog")
    (logs / "garbage.tlog").write_bytes(os.urandom(50_000))
    missing = tmp_path / "missing.tlog"
    out = tmp_path / "out"
    index = run_batch([logs, missing], out, injections=["ahrs:loss@30"], report=True, jobs=2)
    assert index == out / "index.html"
    rows = {Path(r["log"]).name: r for r in json.loads((out / "index.json").read_text())}
    assert set(rows) == {"garbage.tlog", "good.tlog", "missing.tlog"}
    assert rows["good.tlog"]["status"] == "ok"
    assert rows["garbage.tlog"]["status"] == "no data"
    assert rows["missing.tlog"]["status"] == "failed" and "missing.tlog" in rows["missing.tlog"]["error"]
    good_summary = json.loads((out / "good" / "summary.json").read_text())
    assert rows["good.tlog"]["faults"] == 1
    assert rows["good.tlog"]["duration_s"] == good_summary["flight_duration_s"]
    assert rows["good.tlog"]["rms_deg"] == {c: e["rms_deg"] for c, e in good_summary["estimators"].items()
                                           if e.get("rms_deg") is not None}
    assert (out / "good" / "report.html").exists()
    # the index: one row per log, linking the reports, numbers as in each summary.json
    from test_report import parse_report  # not at module level: spawned workers import this file

    parser = parse_report(index)
    table = parser.tables["index"]
    assert len(table) == 1 + 3
    by_name = {r[0]["text"]: r for r in table[1:]}
    header = [c["text"] for c in table[0]]
    col = header.index("RMS roll_deg")
    assert float(by_name["good.tlog"][col]["data-value"]) == good_summary["estimators"]["roll_deg"]["rms_deg"]
    assert by_name["missing.tlog"][1]["text"] == "failed"
    assert 'href="good/report.html"' in index.read_text()


def test_a_crashing_worker_only_fails_its_own_log(tmp_path):
    inputs = [tmp_path / f"{name}.tlog" for name in ("a", "bomb", "c", "d")]
    for path in inputs:
        path.write_bytes(b"x")
    out = tmp_path / "out"
    run_batch(inputs, out, injections=["gps:loss@1"], report=False, jobs=2, _worker=crash_on_bomb)
    rows = {Path(r["log"]).stem: r for r in json.loads((out / "index.json").read_text())}
    assert rows["bomb"]["status"] == "failed" and "died" in rows["bomb"]["error"]
    for name in ("a", "c", "d"):
        assert rows[name]["status"] == "ok", rows[name]
        assert rows[name]["faults"] == 1 and rows[name]["rms_deg"] == {"roll_deg": 1.5}


def test_inputs_expand_and_output_names_are_unique(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "y").mkdir()
    for folder in ("x", "y"):
        (tmp_path / folder / "flight.tlog").write_bytes(b"")
        (tmp_path / folder / "notes.txt").write_text("not a log")
    logs = expand_inputs([tmp_path / "x", str(tmp_path / "y" / "*.tlog"), tmp_path / "x" / "flight.tlog"])
    assert logs == [tmp_path / "x" / "flight.tlog", tmp_path / "y" / "flight.tlog"]
    assert [d.name for d in output_dirs(logs, tmp_path / "o")] == ["flight", "flight_2"]


def test_index_marks_degraded_and_empty(tmp_path):
    def folder(name, summary):
        d = tmp_path / name
        d.mkdir()
        (d / "summary.json").write_text(json.dumps(summary))
        (d / "events.jsonl").write_text('{"time_boot_s": 5.0, "sensor": "gps", "state": "failed"}\n'
                                        '{"time_boot_s": 2.0, "sensor": "mag", "state": "suspect"}\n'
                                        '{"time_boot_s": 9.0, "sensor": "mag", "state": "ok"}\n')
        return {"log": f"{name}.tlog", "out_dir": str(d), "status": "ok", "error": ""}

    noisy = index_row(folder("noisy", {"messages_read": 100, "bad_frames": 30, "rows": 10}))
    empty = index_row(folder("empty", {"messages_read": 50, "bad_frames": 50, "rows": 0}))
    buggy = index_row(folder("buggy", {"messages_read": 100, "bad_frames": 0, "rows": 10,
                                       "component_errors": {"health.epoch: AttributeError": 3}}))
    fine = index_row(folder("fine", {"messages_read": 26183, "bad_frames": 13, "rows": 10,
                                     "log_start_time_boot_s": 1.0,
                                     "injections": [{"spec": "mag:noise=20@3", "start_s": 3.0}]}))
    assert noisy["status"] == "degraded" and "30 bad frames" in noisy["error"]
    assert empty["status"] == "no data"
    assert buggy["status"] == "degraded" and "health.epoch" in buggy["error"]
    assert fine["status"] == "ok"
    assert fine["detections"] == 2 and fine["first_detection_s"] == 2.0
    assert fine["detection_delay_s"] == 1.0  # fault at 1 + 3 s, gps failed at 5 s
    assert noisy["detection_delay_s"] is None  # no fault injected
    page = write_index([noisy, empty, buggy, fine], tmp_path).read_text()
    assert page.count('<tr class="degraded">') == 2 and page.count('<tr class="failed">') == 1
