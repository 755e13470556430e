"""The README's first command, `companion demo`, end to end on a short flight."""

import json
import subprocess
import sys
from pathlib import Path

from test_service_helpers import env


def test_demo_simulates_loses_the_ahrs_replays_and_reports(tmp_path):
    out = tmp_path / "demo"
    run = subprocess.run([sys.executable, "-m", "companion.cli", "demo", "--out", str(out),
                          "--duration", "120"], capture_output=True, text=True, timeout=600,
                         env=env())
    assert run.returncode == 0, run.stderr[-2000:]
    text = run.stdout
    # every path it prints exists
    for label in ("flight:", "estimates:", "events:", "summary:", "report:"):
        line = next(l for l in text.splitlines() if l.startswith(label))
        assert Path(line.split()[1]).exists(), line
    summary = json.loads((out / "replay" / "summary.json").read_text())
    assert summary["injections"][0]["spec"] == "ahrs:loss@60"
    loss = summary["estimators_vs_truth"]["roll_deg"]["during ahrs:loss@60"]
    assert loss["availability"] > 0.95 and loss["rms"] < 5.0  # the virtual roll stood in
    headline = next(l for l in text.splitlines() if l.startswith("while the AHRS was lost"))
    assert f"roll {loss['rms']:.2f} deg" in headline
    events = [json.loads(l) for l in (out / "replay" / "events.jsonl").read_text().splitlines()]
    assert any(e["sensor"] == "ahrs" and e["state"] == "failed" for e in events)
