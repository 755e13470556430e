"""The simulator writes a parseable MAVLink 2 .tlog and a truth sidecar that align."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.sim import builtin_names, read_truth_csv, simulate


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "flight.tlog"
    return simulate("pattern", duration_s=25.0, seed=3, out_path=out)


def _read_all(path):
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path))
    msgs = []
    while True:
        m = conn.recv_match()
        if m is None:
            break
        msgs.append(m)
    return msgs


def test_outputs_exist_with_sidecar_name(flight):
    assert flight.tlog_path.exists() and flight.tlog_path.stat().st_size > 10_000
    assert flight.truth_path.name == "flight.truth.csv"


def test_tlog_parses_with_pymavlink_without_bad_data(flight):
    msgs = _read_all(flight.tlog_path)
    types = [m.get_type() for m in msgs]
    assert "BAD_DATA" not in types
    for name in ("HEARTBEAT", "RAW_IMU", "SCALED_IMU2", "SCALED_PRESSURE", "GPS_RAW_INT",
                 "ATTITUDE", "GLOBAL_POSITION_INT", "VFR_HUD", "WIND", "VIBRATION"):
        assert name in types, name
    vib = [m for m in msgs if m.get_type() == "VIBRATION"][5:]
    # engine vibration is strongest along z (default amplitudes), levels of ~1 m/s^2
    assert all(0.2 < m.vibration_z < 3.0 and m.vibration_z > m.vibration_y for m in vib)
    hbs = [m for m in msgs if m.get_type() == "HEARTBEAT"]
    vehicle = [m for m in hbs if m.get_srcSystem() == 1]
    assert vehicle and all((m.type, m.autopilot) == (1, 3) for m in vehicle)
    # a ground station's heartbeat is in the log too, as in real tlogs
    assert any((m.get_srcSystem(), m.type, m.autopilot) == (255, 6, 8) for m in hbs)
    # MAVLink 2 frames (magic 0xFD)
    raw = flight.tlog_path.read_bytes()
    assert raw[8] == 0xFD
    # tlog timestamps are non-decreasing and start at the fixed epoch 2026-01-01
    stamps = np.array([m._timestamp for m in msgs])
    assert np.all(np.diff(stamps) >= 0)
    assert 1767225600 <= stamps[0] < 1767225600 + 3600


def test_mavlogdump_reads_it(flight):
    tool = Path(sys.executable).with_name("mavlogdump.py")
    cmd = [sys.executable, str(tool)] if tool.exists() else ["mavlogdump.py"]
    proc = subprocess.run(cmd + [str(flight.tlog_path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "RAW_IMU" in proc.stdout and "Traceback" not in proc.stderr
    # one line per frame written: nothing was dropped as bad data
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    assert len(lines) == sum(flight.message_counts.values())
    assert "BAD_DATA" not in proc.stdout


def test_truth_rows_align_with_imu_messages(flight):
    truth = read_truth_csv(flight.truth_path)
    imu = [m for m in _read_all(flight.tlog_path) if m.get_type() == "RAW_IMU"]
    t_imu = np.array([m.time_usec for m in imu]) / 1e6
    assert len(t_imu) == len(truth["time_boot_s"])
    np.testing.assert_allclose(t_imu, truth["time_boot_s"], atol=1e-6)
    # the autopilot clock starts at the scenario's boot time, and the log time is a
    # little later than the autopilot time (link latency), never earlier
    assert truth["time_boot_s"][0] >= flight.boot_time_s
    lag = np.array([m._timestamp for m in imu]) - 1767225600.0 - t_imu
    assert np.all(lag > 0) and np.all(lag < 0.1)


def test_replays_through_companion_replay(flight, tmp_path):
    from companion import replay

    summary = replay.replay_log(flight.tlog_path, tmp_path / "replay")
    assert summary["bad_frames"] == 0 and summary["read_errors"] == 0
    assert summary["component_errors"] == {}
    decoded = summary["decode"]["decoded"]
    assert decoded["ATTITUDE"] > 200 and decoded["GPS_RAW_INT"] > 100
    # the replay's flight length matches the simulated one
    assert summary["flight_duration_s"] == pytest.approx(flight.duration_s, abs=0.5)


def test_same_seed_same_bytes(tmp_path):
    a = simulate("pattern", duration_s=5.0, seed=7, out_path=tmp_path / "a.tlog")
    b = simulate("pattern", duration_s=5.0, seed=7, out_path=tmp_path / "b.tlog")
    c = simulate("pattern", duration_s=5.0, seed=6, out_path=tmp_path / "c.tlog")
    assert a.tlog_path.read_bytes() == b.tlog_path.read_bytes()
    assert a.truth_path.read_text() == b.truth_path.read_text()
    assert a.tlog_path.read_bytes() != c.tlog_path.read_bytes()
    # the seed reaches JSBSim's turbulence too: the true flight itself differs
    assert a.truth_path.read_text() != c.truth_path.read_text()


def test_builtin_scenarios_listed():
    assert "pattern" in builtin_names()
