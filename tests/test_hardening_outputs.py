"""kill -9 in the middle of a replay leaves nothing half-written: every line of
estimates.csv and events.jsonl on disk is complete, summary.json is absent or
whole (written atomically)."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tlog import level_flight

ROOT = Path(__file__).resolve().parents[1]


def check_complete(out: Path) -> int:
    text = (out / "estimates.csv").read_text(encoding="utf-8")
    assert text == "" or text.endswith("\n"), f"half a row at the end: {text[-80:]!r}"
    rows = list(csv.reader(text.splitlines()))
    if rows:
        width = len(rows[0])
        assert all(len(r) == width for r in rows), "a row with missing cells"
    events = out / "events.jsonl"
    if events.exists():
        for line in events.read_text(encoding="utf-8").splitlines(keepends=True):
            assert line.endswith("\n")
            json.loads(line)
    summary = out / "summary.json"
    if summary.exists():
        json.loads(summary.read_text(encoding="utf-8"))
    return max(len(rows) - 1, 0)


@pytest.mark.parametrize("kill_after_bytes", [30_000, 90_000])
def test_kill_9_during_replay_leaves_only_complete_lines(tmp_path, kill_after_bytes):
    log = level_flight(tmp_path / "long.tlog", seconds=120.0)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "companion.cli", "replay", str(log), "--out", str(out),
                             "--no-progress", "--inject", "ahrs:loss@30"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        csv_path = out / "estimates.csv"
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and proc.poll() is None:
            if csv_path.exists() and csv_path.stat().st_size >= kill_after_bytes:
                break
            time.sleep(0.002)
        assert proc.poll() is None, "the replay ended before it could be killed: use a longer log"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    rows = check_complete(out)
    assert rows > 0
