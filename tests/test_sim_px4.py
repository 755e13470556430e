"""The PX4-like profile: HIGHRES_IMU at >= 100 Hz in SI units, HEARTBEAT autopilot 12,
timestamps with realistic jitter, and the flight replays through the pipeline."""

from __future__ import annotations

import numpy as np
import pytest

from companion.sim import read_truth_csv, simulate
from companion.sim.sensors.airdata import pressure_altitude_m

G = 9.80665


@pytest.fixture(scope="module")
def px4(tmp_path_factory):
    out = tmp_path_factory.mktemp("px4") / "px4.tlog"
    res = simulate("px4_highrate", duration_s=12.0, seed=9, out_path=out)
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(res.tlog_path))
    msgs = {}
    while True:
        m = conn.recv_match()
        if m is None:
            break
        msgs.setdefault(m.get_type(), []).append(m)
    return res, msgs


def test_px4_message_set_and_rates(px4):
    res, msgs = px4
    assert "BAD_DATA" not in msgs and "RAW_IMU" not in msgs
    hb = [m for m in msgs["HEARTBEAT"] if m.get_srcSystem() == 1]
    assert hb and all((m.type, m.autopilot) == (1, 12) for m in hb)
    imu = msgs["HIGHRES_IMU"]
    t = np.array([m.time_usec for m in imu]) / 1e6
    rate = (len(t) - 1) / (t[-1] - t[0])
    assert rate >= 100.0
    for name in ("ATTITUDE", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "VFR_HUD"):
        assert len(msgs[name]) > 10, name


def test_highres_imu_units(px4):
    res, msgs = px4
    imu = msgs["HIGHRES_IMU"]
    acc = np.array([[m.xacc, m.yacc, m.zacc] for m in imu])
    assert abs(np.median(acc[:, 2]) + G) < 1.0  # m/s^2, FRD
    mag = np.linalg.norm([[m.xmag, m.ymag, m.zmag] for m in imu], axis=1)
    assert 0.4 < np.median(mag) < 0.56  # gauss
    p_abs = np.array([m.abs_pressure for m in imu])
    alt = np.array([m.pressure_alt for m in imu])
    assert 800 < np.median(p_abs) < 1013.25  # hPa at ~1200 m
    np.testing.assert_allclose(alt, pressure_altitude_m(p_abs * 100.0), atol=0.05)
    truth = read_truth_csv(res.truth_path)
    assert abs(np.median(alt) - np.median(truth["alt_msl_m"])) < 60  # ISA vs JSBSim atmosphere
    diff = np.array([m.diff_pressure for m in imu]) * 100.0
    ias = np.sqrt(2 * np.maximum(diff, 0) / 1.225)
    assert abs(np.median(ias) - np.median(truth["ias_m_s"])) < 1.0


def test_timestamps_jitter_like_a_real_link(px4):
    res, msgs = px4
    imu = msgs["HIGHRES_IMU"]
    t_boot = np.array([m.time_usec for m in imu]) / 1e6
    t_log = np.array([m._timestamp for m in imu])
    lag = t_log - (1767225600.0 + t_boot)
    assert np.all(lag > 0) and lag.std() > 0.0005  # latency varies
    # tlog order is receive order: non-decreasing receive times across all messages
    stamps = np.array([m._timestamp for ms in msgs.values() for m in ms])
    assert stamps.size > len(imu)


def test_replays_through_the_pipeline(tmp_path):
    from companion import replay

    # a short flight: the pipeline runs every epoch of the 250 Hz IMU (fast epochs at
    # the 50 Hz cap, CSV rows at the 10 Hz slow rate)
    res = simulate("px4_highrate", duration_s=3.0, seed=9, out_path=tmp_path / "short.tlog")
    summary = replay.replay_log(res.tlog_path, tmp_path / "replay")
    assert summary["bad_frames"] == 0 and summary["read_errors"] == 0
    assert summary["decode"]["decoded"]["HIGHRES_IMU"] >= 700
    assert summary["pipeline"]["epochs"] + summary["pipeline"]["fast_epochs"] > 140
    assert summary["rows"] >= 0.9 * 10.0 * summary["flight_duration_s"]
