"""Failures scheduled in the data itself show in the logged messages and in the
truth sidecar's ``failure`` column, over exactly their scheduled windows."""

from __future__ import annotations

import numpy as np
import pytest

from companion.sim import Failure, Manoeuvre, load_scenario, read_truth_csv, simulate

WINDOWS = {
    "gps_outage": (4.0, 6.0),
    "pitot_stuck": (11.0, 6.0),
    "pitot_drift": (18.0, 8.0),
    "mag_interference": (27.0, 5.0),
    "gyro_bias_step": (33.0, 5.0),
    "ahrs_loss": (39.0, 4.0),
}


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    sc = load_scenario("sensor_failures")
    fails = tuple(
        Failure(kind=k, start_s=s, duration_s=d, rate=-40.0 if k == "pitot_drift" else -2.0,
                vector=(0.0, 0.0, 0.03) if k == "gyro_bias_step" else
                (0.15, -0.1, 0.2) if k == "mag_interference" else (0.0, 0.0, 0.0))
        for k, (s, d) in WINDOWS.items())
    # a climb during the pitot failures, so a frozen reading differs from the truth
    sc = sc.replace(failures=fails, manoeuvres=(
        Manoeuvre(kind="level", duration_s=10.0),
        Manoeuvre(kind="climb", alt_m=1200.0, ias_m_s=40.0, throttle=1.0),
    ))
    out = tmp_path_factory.mktemp("fail") / "fail.tlog"
    res = simulate(sc, duration_s=46.0, seed=4, out_path=out)
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(res.tlog_path))
    msgs = {}
    while True:
        m = conn.recv_match()
        if m is None:
            break
        msgs.setdefault(m.get_type(), []).append(m)
    return res, read_truth_csv(res.truth_path), msgs


def _t(m, boot):
    for name, scale in (("time_usec", 1e-6), ("time_boot_ms", 1e-3)):
        if hasattr(m, name):
            return getattr(m, name) * scale - boot
    raise AttributeError


def _inside(t, kind, margin=0.0):
    s, d = WINDOWS[kind]
    return (t >= s + margin) & (t < s + d - margin)


def test_truth_failure_column_marks_each_window(flight):
    res, truth, _ = flight
    t = truth["time_boot_s"] - res.boot_time_s
    for kind in WINDOWS:
        marked = np.array([kind in f.split(";") for f in truth["failure"]])
        assert np.array_equal(marked, _inside(t, kind)), kind
    none = ~np.any([_inside(t, k) for k in WINDOWS], axis=0)
    assert none.sum() > 50
    assert np.array_equal(truth["failure"] == "", none)


def test_gps_outage_reports_no_fix(flight):
    res, _, msgs = flight
    gps = msgs["GPS_RAW_INT"]
    t = np.array([_t(m, res.boot_time_s) for m in gps])
    fix = np.array([m.fix_type for m in gps])
    assert np.all(fix[_inside(t, "gps_outage")] < 3)
    assert np.all(fix[~_inside(t, "gps_outage")] >= 3)


def test_pitot_stuck_freezes_and_drift_ramps(flight):
    res, truth, msgs = flight
    sp = msgs["SCALED_PRESSURE"]
    t = np.array([_t(m, res.boot_time_s) for m in sp])
    dp = np.array([m.press_diff for m in sp]) * 100.0  # hPa -> Pa
    ias_true = np.interp(t, truth["time_boot_s"] - res.boot_time_s, truth["ias_m_s"])
    stuck = _inside(t, "pitot_stuck", 0.2)
    assert np.std(dp[stuck]) < 1.0
    assert np.ptp(ias_true[stuck]) > 1.0  # while the real airspeed moved
    drift = _inside(t, "pitot_drift", 0.2)
    slope = np.polyfit(t[drift], dp[drift], 1)[0]
    assert slope == pytest.approx(-40.0, rel=0.15)
    # outside the failures the pitot follows the truth: IAS = sqrt(2 q / rho0)
    ok = (t > 1.0) & (t < WINDOWS["pitot_stuck"][0])
    ias = np.sqrt(2.0 * np.maximum(dp[ok], 0) / 1.225)
    assert np.max(np.abs(ias - ias_true[ok])) < 0.6


def test_mag_interference_and_gyro_bias_step(flight):
    res, _, msgs = flight
    imu = msgs["RAW_IMU"]
    t = np.array([_t(m, res.boot_time_s) for m in imu])
    mag = np.array([[m.xmag, m.ymag, m.zmag] for m in imu]) / 1000.0
    norm = np.linalg.norm(mag, axis=1)
    inside = _inside(t, "mag_interference", 0.2)
    before = (t > WINDOWS["mag_interference"][0] - 5.0) & (t < WINDOWS["mag_interference"][0])
    assert abs(norm[before].mean() - 0.48) < 0.05  # Earth field
    assert abs(norm[inside].mean() - norm[before].mean()) > 0.05
    gz = np.array([m.zgyro for m in imu]) / 1000.0
    inside = _inside(t, "gyro_bias_step", 0.2)
    after = (t >= sum(WINDOWS["gyro_bias_step"])) & (t < sum(WINDOWS["gyro_bias_step"]) + 1.0)
    before = (t > WINDOWS["gyro_bias_step"][0] - 1.0) & (t < WINDOWS["gyro_bias_step"][0])
    step = gz[inside].mean() - 0.5 * (gz[before].mean() + gz[after].mean())
    assert step == pytest.approx(0.03, abs=0.008)


def test_ahrs_loss_silences_attitude(flight):
    res, _, msgs = flight
    att = np.array([_t(m, res.boot_time_s) for m in msgs["ATTITUDE"]])
    assert not np.any(_inside(att, "ahrs_loss"))
    s, d = WINDOWS["ahrs_loss"]
    assert np.any((att > s - 0.5) & (att < s)) and np.any((att >= s + d) & (att < s + d + 0.5))
