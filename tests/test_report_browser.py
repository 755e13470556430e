"""The report and the batch index open in headless Chromium with no console errors,
and the inline table sorting works. Skipped when Debian's ``chromium`` is absent
(CI installs it: ``apt-get install -y chromium``)."""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

from companion.batch import write_index
from companion.report import render_report
from companion.report.synthetic import write_synthetic_outputs

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium not installed "
                                "(Debian: apt-get install -y chromium)")

#: appended to a copy of the page: sorts the accuracy/index table by its first numeric
#: column twice and writes what it saw into the DOM for --dump-dom to show
PROBE = """<script>
window.addEventListener('load', function(){
  var table = document.querySelector('table.sortable#%s');
  var th = table.tHead.rows[0].cells[%d];
  function col(){ return Array.prototype.map.call(table.tBodies[0].rows, function(r){
      return r.cells[%d].getAttribute('data-value') || 'empty'; }).join('|'); }
  th.click(); var asc = col(); th.click(); var desc = col();
  var out = document.createElement('pre'); out.id = 'probe';
  out.textContent = 'ASC=' + asc + '\\nDESC=' + desc + '\\nIMAGES=' +
    Array.prototype.filter.call(document.images, function(i){ return i.complete && i.naturalWidth > 0; }).length
    + '/' + document.images.length;
  document.body.appendChild(out);
});
</script>"""


def chromium(url: str, *extra: str) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory() as profile:
        return subprocess.run(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0", *extra, url],
            capture_output=True, text=True, timeout=120)


def console_errors(stderr: str) -> list:
    """Page console output Chromium logged at warning level or above, or any uncaught error."""
    lines = [line for line in stderr.splitlines() if "CONSOLE" in line]
    return [line for line in lines if not re.search(r":INFO:CONSOLE", line) or "Uncaught" in line]


def test_console_capture_sees_errors(tmp_path):
    """Negative control: a page with a script error is caught by the check below."""
    bad = tmp_path / "bad.html"
    bad.write_text("<html><body><script>undefinedFunction();</script></body></html>")
    result = chromium(bad.as_uri(), "--dump-dom")
    assert any("Uncaught ReferenceError" in line for line in console_errors(result.stderr))


def _probe(page: Path, table_id: str, column: int) -> dict:
    probed = page.with_name(page.stem + "_probe.html")
    probed.write_text(page.read_text().replace("</body>", PROBE % (table_id, column, column) + "</body>"))
    result = chromium(probed.as_uri(), "--dump-dom")
    assert result.returncode == 0, result.stderr[-2000:]
    assert console_errors(result.stderr) == []
    match = re.search(r'<pre id="probe">ASC=(.*)\nDESC=(.*)\nIMAGES=(\d+)/(\d+)</pre>', result.stdout)
    assert match, result.stdout[-2000:]
    values = lambda text: [None if v == "empty" else float(v) for v in text.split("|")]  # noqa: E731
    return {"asc": values(match[1]), "desc": values(match[2]),
            "images_ok": int(match[3]), "images": int(match[4])}


def test_report_opens_without_errors_and_sorts(tmp_path):
    out_dir = write_synthetic_outputs(tmp_path / "r", duration_s=20.0)
    page = render_report(out_dir)
    probe = _probe(page, "accuracy", 4)  # RMS error (this replay)
    assert probe["images"] == len(list(out_dir.glob("*.png"))) == probe["images_ok"]
    for order, reverse in (("asc", False), ("desc", True)):
        numbers = [v for v in probe[order] if v is not None]
        assert numbers == sorted(numbers, reverse=reverse) and len(numbers) >= 5
        assert probe[order][len(numbers):] == [None] * (len(probe[order]) - len(numbers))  # empty last
    shot = tmp_path / "shot.png"
    result = chromium(page.as_uri(), f"--screenshot={shot}", "--window-size=1400,3000")
    assert result.returncode == 0 and shot.stat().st_size > 50_000
    assert console_errors(result.stderr) == []


def test_index_opens_without_errors_and_sorts(tmp_path):
    rows = [{"log": f"/logs/{n}.tlog", "out_dir": n, "status": s, "error": e, "duration_s": d,
             "messages": m, "bad_frames": 0, "faults": 1, "detections": 2, "first_detection_s": 3.0,
             "rms_deg": {"roll_deg": r}, "report": None}
            for n, s, e, d, m, r in (("a", "ok", "", 50.0, 100, 3.0), ("b", "failed", "boom", None, None, None),
                                     ("c", "ok", "", 20.0, 40, 1.0))]
    page = write_index(rows, tmp_path)
    probe = _probe(page, "index", 3)  # duration
    assert probe["asc"] == [20.0, 50.0, None] and probe["desc"] == [50.0, 20.0, None]
