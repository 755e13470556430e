"""End-to-end replay: real log, DataFlash log, determinism, corrupt input."""

import csv
import json
import random

import pytest

from companion.replay import replay_log
from companion.cli import main as cli_main
from dataflash import DataFlashWriter
from real_data import ALFA_TLOG, require
from tlog import level_flight


def read_rows(out):
    with open(out / "estimates.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_real_arduplane_log_replays_with_all_outputs(tmp_path):
    out = tmp_path / "alfa"
    summary = replay_log(require(ALFA_TLOG), out, injections=["ahrs:loss@60"])
    rows = read_rows(out)
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["messages_read"] == summary["messages_read"] > 25_000
    assert 5 <= on_disk["bad_frames"] <= 30
    assert on_disk["flight_duration_s"] == pytest.approx(132, abs=3)
    # one row per RAW_IMU (10 Hz): at least 10 Hz, at most the IMU rate
    rate = len(rows) / on_disk["flight_duration_s"]
    assert 9.5 <= rate <= 10.5
    for column in ["time_boot_s", "log_time_s", "roll_deg", "pitch_deg", "heading_deg", "track_deg",
                   "groundspeed_m_s", "roll_source", "pitch_source", "heading_source",
                   "ref_roll_deg", "ref_pitch_deg", "ref_yaw_deg"]:
        assert column in rows[0]
    refs = [float(r["ref_roll_deg"]) for r in rows if r["ref_roll_deg"]]
    assert len(refs) > 0.9 * len(rows)
    assert -60 < min(refs) < -40 and 40 < max(refs) < 55  # README: roll -55..+48 deg
    # the injected AHRS loss: the hardware AHRS is never the source after 60 s
    t0 = float(rows[0]["time_boot_s"])
    after = [r for r in rows if float(r["time_boot_s"]) - t0 > 61]
    assert after and all(r["roll_source"] != "ahrs" for r in after)
    before = [r for r in rows if 5 < float(r["time_boot_s"]) - t0 < 59]
    assert sum(r["roll_source"] == "ahrs" for r in before) > 0.9 * len(before)
    # reference is the recorded attitude even while the AHRS is "lost"
    assert sum(1 for r in after if r["ref_roll_deg"]) > 0.9 * len(after)
    assert on_disk["injections"][0]["spec"] == "ahrs:loss@60"
    assert "roll_deg" in on_disk["estimators"]


def test_same_log_twice_gives_identical_files(tmp_path):
    path = level_flight(tmp_path / "f.tlog", seconds=8)
    a = replay_log(path, tmp_path / "a", injections=["mag:noise=20@2", "ahrs:loss@4"])
    b = replay_log(path, tmp_path / "b", injections=["mag:noise=20@2", "ahrs:loss@4"])
    for name in ["estimates.csv", "events.jsonl"]:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    strip = lambda s: {k: v for k, v in s.items() if k not in ("wall_time_s", "realtime_factor", "input")}
    assert strip(a) == strip(b)


def test_synthetic_values_reach_the_csv_in_degrees(tmp_path):
    path = level_flight(tmp_path / "f.tlog", seconds=6, roll_deg=10.0)
    replay_log(path, tmp_path / "o")
    rows = [r for r in read_rows(tmp_path / "o") if r["ref_roll_deg"]]
    assert rows
    # noise: attitude sigma 0.002 rad = 0.11 deg, course 0.1 deg, speed 0.05 m/s
    assert float(rows[-1]["ref_roll_deg"]) == pytest.approx(10.0, abs=0.5)
    assert float(rows[-1]["ref_yaw_deg"]) == pytest.approx(90.0, abs=0.5)
    assert float(rows[-1]["track_deg"]) == pytest.approx(90.0, abs=0.5)
    assert float(rows[-1]["groundspeed_m_s"]) == pytest.approx(20.0, abs=0.3)


def test_dataflash_bin_log_replays_with_units(tmp_path):
    rng = random.Random(3)
    n = lambda sigma: rng.gauss(0.0, sigma)  # noqa: E731 - realistic sensor noise, nothing frozen
    w = DataFlashWriter()
    for i in range(200):  # 20 s at 10 Hz
        us = 5_000_000 + i * 100_000
        w.write("IMU", TimeUS=us, I=0, GyrX=0.01 + n(0.002), GyrY=n(0.002), GyrZ=0.05 + n(0.002),
                AccX=0.3 + n(0.05), AccY=n(0.05), AccZ=-9.79 + n(0.05))
        w.write("ATT", TimeUS=us, DesRoll=0, Roll=12.5, DesPitch=0, Pitch=3.25, DesYaw=0, Yaw=271.5)
        w.write("BARO", TimeUS=us, I=0, Alt=120.0 + n(0.2), Press=99_900.0 + n(2), Temp=20.0, CRt=n(0.1))
        w.write("ARSP", TimeUS=us, I=0, Airspeed=21.0 + n(0.2), DiffPress=270.0 + n(3), Temp=20.0)
        w.write("MAG", TimeUS=us, I=0, MagX=200 + int(n(3)), MagY=-40 + int(n(3)), MagZ=400 + int(n(3)))
        if i % 2 == 0:
            lng = -79.8995372 - 22.5 * (i / 10) / 84_600.0  # flying west
            w.write("GPS", TimeUS=us, I=0, Status=3, GMS=0, GWk=0, NSats=12, HDop=0.8,
                    Lat=40.5914601 + n(1e-6), Lng=lng + n(1e-6), Alt=350.0 + n(0.3), Spd=22.5 + n(0.05),
                    GCrs=268.0 + n(0.05), VZ=-0.5 + n(0.05))
    path = w.save(tmp_path / "flight.bin")
    summary = replay_log(path, tmp_path / "o")
    assert summary["input_kind"] == "bin"
    assert summary["decode"]["decoded"]["IMU"] == 200 and summary["decode"]["decoded"]["GPS"] == 100
    all_rows = read_rows(tmp_path / "o")
    assert len(all_rows) == pytest.approx(200, abs=2)
    rows = [r for r in all_rows if r["ref_roll_deg"]]
    last = rows[-1]
    # ATT is in centidegrees on disk ('c'/'C' formats): DFReader scaling must reach the CSV exactly
    assert float(last["ref_roll_deg"]) == pytest.approx(12.5, abs=1e-3)
    assert float(last["ref_pitch_deg"]) == pytest.approx(3.25, abs=1e-3)
    assert float(last["ref_yaw_deg"]) == pytest.approx(271.5, abs=1e-3)
    tracks = [float(r["track_deg"]) for r in all_rows if r["track_deg"]]
    speeds = [float(r["groundspeed_m_s"]) for r in all_rows if r["groundspeed_m_s"]]
    assert tracks and speeds
    assert sum(tracks) / len(tracks) == pytest.approx(268.0, abs=0.2)  # GCrs in degrees
    assert sum(speeds) / len(speeds) == pytest.approx(22.5, abs=0.1)  # Spd in m/s


def test_corrupt_inputs_replay_to_the_end_with_problems_counted(tmp_path):
    clean = level_flight(tmp_path / "clean.tlog", seconds=10, nan_at=(20, 40), jump_at=15.0)
    data = bytearray(clean.read_bytes())
    rng = random.Random(7)
    for _ in range(5):  # random bytes spliced in
        at = rng.randrange(100, len(data) - 100)
        data[at:at] = bytes(rng.randrange(256) for _ in range(rng.randrange(5, 60)))
    data = data[: len(data) - 37]  # truncated mid-frame
    corrupt = tmp_path / "corrupt.tlog"
    corrupt.write_bytes(bytes(data))
    summary = replay_log(corrupt, tmp_path / "o")
    # to the end: 10 s of a 20 Hz IMU are 200 epochs (the bound was > 100 rows when
    # every epoch was a row); rows now come at the 10 Hz slow rate: > half of 100
    assert summary["pipeline"]["epochs"] + summary["pipeline"]["fast_epochs"] > 100
    assert summary["rows"] > 50
    problems = (summary["bad_frames"] + sum(summary["decode"]["rejected"].values())
                + sum(summary["pipeline"]["timebase"].values()))
    assert summary["decode"]["rejected"].get("ATTITUDE: non-finite field", 0) >= 1
    assert summary["pipeline"]["timebase"].get("time_jump", 0) == 1
    assert summary["bad_frames"] >= 1
    assert problems >= 4
    rows = read_rows(tmp_path / "o")
    assert float(rows[-1]["time_boot_s"]) > 110  # reached the end, past the jump


def test_missing_stream_leaves_cells_empty_not_stale(tmp_path):
    path = level_flight(tmp_path / "nogps.tlog", seconds=6, skip_gps=True)
    replay_log(path, tmp_path / "o")
    rows = read_rows(tmp_path / "o")
    assert rows and all(r["track_deg"] == "" and r["groundspeed_m_s"] == "" for r in rows)


def test_cli_rejects_a_malformed_injection_clearly(tmp_path, capsys):
    path = level_flight(tmp_path / "f.tlog", seconds=2)
    code = cli_main(["replay", str(path), "--out", str(tmp_path / "o"), "--inject", "gps:boom@3"])
    assert code == 2
    assert "unknown mode 'boom'" in capsys.readouterr().err


def test_cli_prints_where_results_are(tmp_path, capsys):
    path = level_flight(tmp_path / "f.tlog", seconds=3)
    assert cli_main(["replay", str(path), "--out", str(tmp_path / "o"), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "estimates.csv" in printed and "summary.json" in printed


def test_real_px4_ulog_replays(tmp_path):
    from real_data import PX4_ULG

    summary = replay_log(require(PX4_ULG), tmp_path / "px4")
    assert summary["input_kind"] == "ulg"
    assert summary["flight_duration_s"] == pytest.approx(69, abs=3)  # README: 69 s
    rows = read_rows(tmp_path / "px4")
    # ~250 Hz sensor_combined: fast epochs at the 50 Hz output ceiling, CSV rows at
    # the 10 Hz slow rate
    epochs = summary["pipeline"]["epochs"] + summary["pipeline"]["fast_epochs"]
    assert 45 <= epochs / summary["flight_duration_s"] <= 51
    assert 9.5 <= len(rows) / summary["flight_duration_s"] <= 10.5
    refs = [float(r["ref_roll_deg"]) for r in rows if r["ref_roll_deg"]]
    assert len(refs) > 0.95 * len(rows)
    assert 10 < max(abs(v) for v in refs) < 35  # moved by hand, roll about +-22 deg
