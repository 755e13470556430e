"""The tolerance-based identity of ``benchmarks/check_outputs_identical.py --rtol``
(issue 15): numbers may move within the tolerance or one printed digit, text and counts
may not."""

import json
from pathlib import Path

from benchmarks.check_outputs_identical import compare

HEADER = "log_time_s,roll_deg,roll_source"


def _case(root: Path, rows: list[str], events: list[dict], summary: dict) -> Path:
    case = root / "real"
    case.mkdir(parents=True)
    (case / "estimates.csv").write_text("\n".join([HEADER, *rows]) + "\n")
    (case / "events.jsonl").write_text("".join(json.dumps(e) + "\n" for e in events))
    (case / "summary.json").write_text(json.dumps(summary))
    return root


BASE_ROWS = ["0.1,12.3456,ekf", "0.2,-0.0001,ahrs"]
BASE_EVENTS = [{"t": 1.25, "kind": "switch", "sigma": 0.0123456789}]
BASE_SUMMARY = {"rms": {"roll_deg": 1.234567891234}, "wall_time_s": 3.0}


def _base(tmp_path: Path) -> Path:
    base = tmp_path / "a"
    return base if base.exists() else _case(base, BASE_ROWS, BASE_EVENTS, BASE_SUMMARY)


def test_a_flipped_last_digit_and_a_tiny_relative_change_pass(tmp_path, capsys):
    other = _case(tmp_path / "b", ["0.1,12.3457,ekf", "0.2,-0.0001,ahrs"],
                  [{"t": 1.25, "kind": "switch", "sigma": 0.0123456789 * (1 + 1e-12)}],
                  {"rms": {"roll_deg": 1.234567891234 * (1 + 1e-11)}, "wall_time_s": 9.0})
    assert not compare(_base(tmp_path), other)  # not byte-identical
    assert compare(_base(tmp_path), other, rtol=1e-9)
    assert "ALL IDENTICAL WITHIN RTOL" in capsys.readouterr().out


def test_a_number_beyond_the_tolerance_fails(tmp_path):
    other = _case(tmp_path / "b", ["0.1,12.3458,ekf", "0.2,-0.0001,ahrs"], BASE_EVENTS,
                  BASE_SUMMARY)
    assert not compare(_base(tmp_path), other, rtol=1e-9)
    summary = _case(tmp_path / "c", BASE_ROWS, BASE_EVENTS,
                    {"rms": {"roll_deg": 1.234567891234 * (1 + 1e-6)}, "wall_time_s": 3.0})
    assert not compare(_base(tmp_path), summary, rtol=1e-9)


def test_a_changed_source_or_a_missing_event_fails(tmp_path):
    source = _case(tmp_path / "b", ["0.1,12.3456,ahrs", "0.2,-0.0001,ahrs"], BASE_EVENTS,
                   BASE_SUMMARY)
    assert not compare(_base(tmp_path), source, rtol=1e-9)
    events = _case(tmp_path / "c", BASE_ROWS, [], BASE_SUMMARY)
    assert not compare(_base(tmp_path), events, rtol=1e-9)
    rows = _case(tmp_path / "d", BASE_ROWS[:1], BASE_EVENTS, BASE_SUMMARY)
    assert not compare(_base(tmp_path), rows, rtol=1e-9)


def test_flipped_flags_counts_event_times_and_infinities_fail(tmp_path):
    """review20a: integers, JSON floats beyond rtol, non-finite values and types."""
    base = _case(tmp_path / "a", ["0.1,12.3456,0", "0.2,inf,1"],
                 [{"t": 917.07, "sigma": 0.5, "count": 3, "ok": True}], BASE_SUMMARY)
    mutations = {
        "flag": (["0.1,12.3456,1", "0.2,inf,1"], None),
        "inf": (["0.1,12.3456,0", "0.2,0.7,1"], None),
        "-inf": (["0.1,12.3456,0", "0.2,-inf,1"], None),
        "event_time": (None, {"t": 917.08}),
        "sigma": (None, {"sigma": 0.6}),
        "count": (None, {"count": 4}),
        "bool_as_int": (None, {"ok": 1}),
    }
    for name, (rows, event_change) in mutations.items():
        event = {"t": 917.07, "sigma": 0.5, "count": 3, "ok": True, **(event_change or {})}
        other = _case(tmp_path / name, rows or ["0.1,12.3456,0", "0.2,inf,1"], [event],
                      BASE_SUMMARY)
        assert not compare(base, other, rtol=1e-9), name
    same = _case(tmp_path / "same", ["0.1,12.3457,0", "0.2,inf,1"],
                 [{"t": 917.07 * (1 + 1e-13), "sigma": 0.5, "count": 3, "ok": True}],
                 BASE_SUMMARY)
    assert compare(base, same, rtol=1e-9)
