"""Report rendering on format-conformant fixture folders (no replay needed)."""

from __future__ import annotations

import base64
import json
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest

from companion.report import render_report
from companion.report.data import axis_of, load_outputs
from companion.report.injections import parse_injections
from companion.report.paper import TABLE_1
from companion.report.synthetic import write_synthetic_outputs


class ReportParser(HTMLParser):
    """Collects the accuracy table cells (with data-metric/data-value), the embedded
    images and every external reference."""

    def __init__(self):
        super().__init__()
        self.tables = {}
        self._table = None
        self._row = None
        self._cell = None
        self.images = {}
        self.error_rows = {}  # estimate column -> errors_<axis>.png that has its row
        self.external = []
        self.scripts_with_src = 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for key in ("src", "href"):
            if key in a and re.match(r"^(https?:)?//", a[key] or ""):
                self.external.append(a[key])
        if tag == "script" and "src" in a:
            self.scripts_with_src += 1
        if tag == "table":
            self._table = a.get("id")
            self.tables[self._table] = []
        elif tag == "tr" and self._table is not None:
            self._row = []
        elif tag in ("td", "th") and self._row is not None:
            self._cell = {"text": "", **a}
        elif tag == "figure" and a.get("data-columns"):
            for column in a["data-columns"].split():
                self.error_rows[column] = a.get("id")
        elif tag == "img":
            self.images[a.get("data-file")] = a.get("src", "")

    def handle_data(self, data):
        if self._cell is not None:
            self._cell["text"] += data

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self._row.append(self._cell)
            self._cell = None
        elif tag == "tr" and self._row is not None:
            self.tables[self._table].append(self._row)
            self._row = None
        elif tag == "table":
            self._table = None


def parse_report(path: Path) -> ReportParser:
    parser = ReportParser()
    parser.feed(path.read_text(encoding="utf-8"))
    return parser


def accuracy_by_column(parser: ReportParser) -> dict:
    """column -> {metric: cell} from the accuracy table."""
    out = {}
    for row in parser.tables["accuracy"][1:]:
        column = row[3]["text"]
        out[column] = {c["data-metric"]: c for c in row if "data-metric" in c}
    return out


def check_report_content(out_dir: Path, html_path: Path) -> ReportParser:
    """The checks every rendered report must pass (also used by the replay/sim tests)."""
    summary = json.loads((out_dir / "summary.json").read_text())
    parser = parse_report(html_path)
    assert parser.external == [] and parser.scripts_with_src == 0
    # every figure: written as PNG and embedded byte-identical
    pngs = sorted(p.name for p in out_dir.glob("*.png"))
    assert pngs and sorted(parser.images) == pngs
    for name, src in parser.images.items():
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1]) == (out_dir / name).read_bytes()
    for axis in ("roll", "pitch", "heading"):
        assert f"attitude_{axis}.png" in pngs
    assert "health_timeline.png" in pngs
    # table numbers equal summary.json
    table = accuracy_by_column(parser)
    for column, entry in summary.get("estimators", {}).items():
        assert column in table, column
        unit = "m_s" if "rms_m_s" in entry else "deg"  # speeds are scored in m/s
        for metric, key in (("rms", f"rms_{unit}"), ("max", f"max_{unit}"), ("availability", "availability")):
            value = entry.get(key)
            cell = table[column][metric]
            if isinstance(value, (int, float)):
                assert float(cell["data-value"]) == value
                scale, digits = (100.0, 1) if metric == "availability" else (1.0, 2)
                assert cell["text"].startswith(f"{value * scale:.{digits}f}")
            else:
                assert cell["data-value"] == ""
    for paper in TABLE_1:  # the paper's own numbers sit beside ours
        assert float(table[paper.column]["paper"]["data-value"]) == paper.rms_deg
    return parser


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    out_dir = write_synthetic_outputs(tmp_path_factory.mktemp("synthetic"))
    return out_dir, render_report(out_dir)


def test_report_content_matches_summary(rendered):
    out_dir, html_path = rendered
    assert html_path == out_dir / "report.html"
    parser = check_report_content(out_dir, html_path)
    names = set(parser.images)
    expected = {"roll_yaw_rate_deg": "roll", "roll_track_rate_deg": "roll", "ekf_roll_deg": "roll",
                "roll_deg": "roll", "pitch_accel_deg": "pitch", "ekf_pitch_deg": "pitch", "pitch_deg": "pitch",
                "heading_gps_wind_deg": "heading", "ekf_yaw_deg": "heading", "heading_deg": "heading"}
    assert parser.error_rows == {c: f"errors_{axis}.png" for c, axis in expected.items()}
    assert {"prefilter_bandwidth.png", "prefilter_spectrogram.png"} <= names
    # rows of the paper that this replay lacks are listed as such
    table = {row[3]["text"]: row[-1]["text"] for row in parser.tables["accuracy"][1:]}
    assert table["pitch_fpa_aoa_deg"] == "not in this replay"
    assert table["roll_yaw_rate_deg"] == "scored"
    # the health events and the injected fault are listed
    events = parser.tables["events"][1:]
    assert [r[2]["text"] for r in events].count("failed") == 1
    assert parser.tables["injections"][1][0]["text"] == "ahrs:loss"
    assert float(parser.tables["injections"][1][1]["data-value"]) == pytest.approx(130.0)


def test_report_is_reproducible(rendered, tmp_path):
    out_dir, html_path = rendered
    again = write_synthetic_outputs(tmp_path / "again")
    render_report(again)
    assert (again / "report.html").read_bytes() == html_path.read_bytes()
    for png in out_dir.glob("*.png"):
        assert (again / png.name).read_bytes() == png.read_bytes(), png.name


def test_new_estimator_columns_are_discovered(tmp_path):
    out_dir = write_synthetic_outputs(tmp_path / "o", duration_s=10.0, with_accel=False)
    lines = (out_dir / "estimates.csv").read_text().splitlines()
    head = lines[0].split(",")
    ref = head.index("ref_roll_deg")
    lines = [lines[0] + ",roll_brand_new_deg,health_mask"] + [
        line + f",{float(line.split(',')[ref]) + 1.0:.6f},3" for line in lines[1:]]
    (out_dir / "estimates.csv").write_text("\n".join(lines) + "\n")
    outputs = load_outputs(out_dir)
    by_column = {e.column: e.axis for e in outputs.estimators}
    assert by_column["roll_brand_new_deg"] == "roll"
    assert "health_mask" not in by_column and "accel_bandwidth_hz" not in by_column
    parser = parse_report(render_report(out_dir))
    assert parser.error_rows["roll_brand_new_deg"] == "errors_roll.png"
    row = accuracy_by_column(parser)["roll_brand_new_deg"]
    assert row["rms"]["data-value"] == ""  # not scored by the summary: not re-scored here
    assert "prefilter_spectrogram.png" not in parser.images  # no raw/filtered accel columns


def test_axis_from_summary_beats_prefix():
    assert axis_of("pitch_accel_deg") == "pitch"
    assert axis_of("ekf_yaw_deg") == "heading"
    assert axis_of("track_wind_deg") == "track"
    assert axis_of("groundspeed_wind_m_s") == "groundspeed"
    assert axis_of("odd_name_deg") is None
    assert axis_of("odd_name_deg", {"reference": "ref_roll_deg"}) == "roll"
    assert axis_of("pitch_x_deg", {"axis": "yaw"}) == "heading"


def test_injections_from_dicts_and_specs():
    summary = {"injections": ["gps:loss@300:330", {"spec": "ahrs:loss@120", "sensor": "ahrs",
                                                   "mode": "loss", "start_s": 120.0, "end_s": None},
                              "nonsense", 42]}
    drawn, skipped = parse_injections(summary, log_start_boot_s=10.0)
    assert [(d.label, d.start_s, d.end_s) for d in drawn] == [
        ("gps:loss@300:330", 310.0, 340.0), ("ahrs:loss@120", 130.0, None)]
    assert skipped == 2
    drawn, _ = parse_injections({**summary, "log_start_time_boot_s": 0.0}, log_start_boot_s=10.0)
    assert drawn[0].start_s == 300.0


def test_bad_folder_still_renders(tmp_path):
    out_dir = write_synthetic_outputs(tmp_path / "bad", duration_s=5.0, with_accel=False)
    (out_dir / "events.jsonl").write_text('{"time_boot_s": 101, "sensor": "gps", "state": "failed"}\n'
                                         "not json\n{\"no_time\": 1}\n")
    (out_dir / "summary.json").write_text("{broken")
    with (out_dir / "estimates.csv").open("a") as handle:
        handle.write("1,2,3\n")
    text = render_report(out_dir).read_text()
    assert "summary.json unreadable" in text
    assert "events.jsonl: 2 unreadable lines" in text
    assert "1 rows with a wrong number of cells" in text
    empty = tmp_path / "empty"
    empty.mkdir()
    text = render_report(empty).read_text()
    assert "estimates.csv missing" in text


def test_cli_renders_and_rejects_non_output_folder(tmp_path, capsys):
    from companion.cli import main

    out_dir = tmp_path / "cli"  # a replay with no rows: the CLI routing is what is tested
    out_dir.mkdir()
    (out_dir / "estimates.csv").write_text("time_boot_s,log_time_s,roll_deg\n")
    (out_dir / "summary.json").write_text('{"input": "x.tlog", "estimators": {}}')
    assert main(["report", str(out_dir)]) == 0
    assert (out_dir / "report.html").exists()
    assert str(out_dir / "report.html") in capsys.readouterr().out
    assert main(["report", str(tmp_path / "nowhere")]) == 2
