"""What a GNSS fix's time stamp means (issue 13, docs/ekf.md "GNSS time stamps").

* The decoder says when GPS_RAW_INT carried no usable autopilot time (UNIX
  ``time_usec``): the fix is then timed at its arrival (``time_from_arrival``).
* Such a fix is fused ``gnss_arrival_delay_s`` earlier than its stamp; a fix with the
  autopilot's own stamp is not (synthetic turns with exact truth, EKF alone).
* The receiver's lateness measured against the autopilot's navigation velocity
  (GLOBAL_POSITION_INT): a known shift recovered; identical streams give 0; straight
  flight gives no estimate; the real 10 Hz tlog, an alfa_2hz flight and JSBSim as
  measured; the EKF re-times its fixes by it (synthetic turns).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2
from real_data import ALFA_2HZ_DIR, ALFA_TLOG, require

from companion.ekf import EkfConfig
from companion.ekf.gnss_nav_lag import NavVelocityLag, nav_lag_of
from companion.ekf.synthetic import angle_error, run_component
from companion.replay import open_input
from companion.samples import NAV_SOLUTION_INSTANCE, GpsSample
from companion.timebase import TimeAligner
from mavlink_bridge.decode import Decoder

STAMP_LATE_S = 0.2


def _gps_raw(time_usec):
    link = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    msg = mav2.MAVLink_gps_raw_int_message(time_usec, 3, 473977420, 85455940, 500000, 100, 100,
                                           1800, 9000, 12)
    return mav2.MAVLink(None).parse_buffer(msg.pack(link))[0]  # real bytes, parsed back


def test_decoder_says_when_a_gps_fix_has_no_autopilot_time():
    decoder = Decoder()
    boot = decoder.decode(_gps_raw(917_028_000), 1000.0)[0]
    unix = decoder.decode(_gps_raw(1_531_943_810_933_502), 1000.0)[0]
    assert boot.time_s == pytest.approx(917.028) and not boot.time_from_arrival
    assert math.isnan(unix.time_s) and unix.time_from_arrival
    # and the time base keeps the flag when it times the fix
    tb = TimeAligner()
    imu_like = dataclasses.replace(boot, instance=100, time_from_arrival=False)  # a timed stream
    tb.push(imu_like)
    out = tb.push(dataclasses.replace(unix, log_time_s=1000.1))
    assert out and out[-1].time_from_arrival and math.isfinite(out[-1].time_s)


def _stamped_late(samples, arrival: bool):
    """Every GPS fix stamped STAMP_LATE_S after its instant (and delivered in time
    order at that stamp), marked as timed at arrival or not."""
    out = [dataclasses.replace(s, time_s=s.time_s + STAMP_LATE_S, log_time_s=s.log_time_s + STAMP_LATE_S,
                               time_from_arrival=arrival) if isinstance(s, GpsSample) else s
           for s in samples]
    return sorted(out, key=lambda s: s.time_s)


def _rms_deg(a, b):
    d = np.degrees(angle_error(a, b))
    return float(np.sqrt(np.nanmean(d ** 2)))


#: the attitude model before issue 13's fourth pass (examples/ekf-course-as-heading.toml)
COURSE_AS_HEADING = dict(att_course_bias_state=False, att_gnss_gravity_aids_yaw=False,
                         gnss_nav_lag=False, att_gnss_gravity_yaw_consider_deg=5.0)


@pytest.mark.parametrize("model, yaw_bound", [
    ("course_as_heading", 0.1),
    # the defaults (crab state, ψ aided by the GNSS gravity): a fix fused 0.2 s after
    # it was in order reaches ψ along the weak ψ − c direction (as the 70 ms case of
    # test_late_measurements.py): measured 0.216° against 1.87° left late
    ("defaults", 0.3),
])
def test_arrival_timed_fix_gets_the_arrival_delay_autopilot_timed_does_not(turning_flight, model, yaw_bound):
    fl = turning_flight
    keys = COURSE_AS_HEADING if model == "course_as_heading" else {}
    cfg = EkfConfig(gnss_arrival_delay_s=STAMP_LATE_S, **keys)
    in_order = run_component(fl.samples, config=EkfConfig(**keys))
    arrival = run_component(_stamped_late(fl.samples, arrival=True), config=cfg)
    arrival_ignored = run_component(_stamped_late(fl.samples, arrival=True), config=EkfConfig(**keys))
    autopilot = run_component(_stamped_late(fl.samples, arrival=False), config=cfg)
    autopilot_plain = run_component(_stamped_late(fl.samples, arrival=False), config=EkfConfig(**keys))
    assert arrival.component.diagnostics()["counters"]["gnss_arrival_timed"] >= 250
    assert autopilot.component.diagnostics()["counters"]["gnss_arrival_timed"] == 0
    # an autopilot-stamped fix keeps its stamp: the delay changes nothing at all
    assert np.array_equal(autopilot.yaw, autopilot_plain.yaw, equal_nan=True)
    assert np.array_equal(autopilot.pos, autopilot_plain.pos, equal_nan=True)
    # the arrival-timed one is fused at its instant: as the in-order run, not as the late one
    m = arrival.t > 15.0
    yaw_fixed = _rms_deg(arrival.yaw[m], in_order.yaw[m])
    yaw_late = _rms_deg(arrival_ignored.yaw[m], in_order.yaw[m])
    assert yaw_fixed < yaw_bound and yaw_fixed < 0.2 * yaw_late, (yaw_fixed, yaw_late)
    dpos = np.sqrt(np.nanmean(np.sum((arrival.pos[m] - in_order.pos[m]) ** 2, axis=1)))
    dpos_late = np.sqrt(np.nanmean(np.sum((arrival_ignored.pos[m] - in_order.pos[m]) ** 2, axis=1)))
    assert dpos < 0.5 * dpos_late, (dpos, dpos_late)


def test_ekf_retimes_receiver_fixes_by_the_measured_lateness(turning_flight):
    """Autopilot-stamped fixes 0.2 s after their instant, plus the navigation velocity
    (exact, 4 Hz, its own time): with gnss_nav_lag the EKF finds the 0.2 s and fuses
    the fixes as the in-order run does."""
    fl = turning_flight
    nav = [GpsSample(t, t, 3, 0.0, 0.0, 0.0, (float(fl.truth_at("vel_n", [t])[0]),
                                                float(fl.truth_at("vel_e", [t])[0]), 0.0),
                     instance=NAV_SOLUTION_INSTANCE, source="GLOBAL_POSITION_INT")
           for t in np.arange(0.0, fl.samples[-1].time_s, 0.25)]
    stamped = sorted(_stamped_late(fl.samples, arrival=False) + nav, key=lambda s: s.time_s)
    in_order = run_component(fl.samples)
    fixed = run_component(stamped, config=EkfConfig(gnss_nav_lag=True))
    late = run_component(stamped, config=EkfConfig(gnss_nav_lag=False))  # the stamps as they are
    assert fixed.component.diagnostics()["gnss_fix_lag_s"] == pytest.approx(STAMP_LATE_S, abs=0.01)
    assert late.component.diagnostics()["gnss_fix_lag_s"] is None
    m = fixed.t > 15.0
    yaw_fixed = _rms_deg(fixed.yaw[m], in_order.yaw[m])
    yaw_late = _rms_deg(late.yaw[m], in_order.yaw[m])
    assert yaw_fixed < 0.3 * yaw_late, (yaw_fixed, yaw_late)


def _turning_velocity(t):
    return 20.0 * np.cos(0.2 * t), 20.0 * np.sin(0.2 * t)


def _feed(est, shift_s, turning=True, seconds=60.0):
    for i in range(int(seconds * 4)):  # navigation velocity 4 Hz, its own instants
        t = 0.25 * i
        vn, ve = _turning_velocity(t) if turning else (20.0, 0.0)
        est.add_nav(t, vn, ve)
        tf = 0.2 * i + 0.05  # fixes at 5 Hz, stamped shift_s after their instant
        vn, ve = _turning_velocity(tf) if turning else (20.0, 0.0)
        est.add_fix(tf + shift_s, vn, ve)


def test_nav_lag_recovers_a_known_shift_and_nothing_else():
    make = lambda: NavVelocityLag.from_config(EkfConfig(gnss_nav_lag=True))  # noqa: E731
    shifted, same, straight = make(), make(), make()
    _feed(shifted, 0.15)
    _feed(same, 0.0)
    _feed(straight, 0.15, turning=False)
    assert shifted.lag_s == pytest.approx(0.15, abs=0.01)
    assert same.lag_s == pytest.approx(0.0, abs=0.005)
    assert straight.lag_s is None  # every lag fits: no information


def _nav_lag_of(path):
    source, batches, _ = open_input(path)
    tb = TimeAligner()
    try:
        return nav_lag_of((o for batch in batches for s in batch for o in tb.push(s)),
                          EkfConfig(gnss_nav_lag=True))
    finally:
        source.close()


def test_nav_lag_on_real_logs():
    # ArduPilot stamps GPS_RAW_INT when the receiver's message reaches it: ≈ 0.16-0.18 s
    # behind its navigation velocity; the alfa_2hz GPS is that navigation velocity
    assert _nav_lag_of(require(ALFA_TLOG)) == pytest.approx(0.17, abs=0.04)
    flight = sorted(require(ALFA_2HZ_DIR).glob("*.tlog"))[0]
    assert _nav_lag_of(flight) == pytest.approx(0.0, abs=0.01)


def test_nav_lag_finds_the_simulated_receivers_latency(tmp_path):
    """JSBSim receiver: each fix describes the state 0.15 s before its stamp
    (``[sensors.gps] latency_s``); GLOBAL_POSITION_INT is the true state at its time."""
    from companion.sim import load_scenario, simulate

    res = simulate(load_scenario("rate_sweep"), duration_s=60.0, seed=7, out_path=tmp_path / "f.tlog")
    assert _nav_lag_of(res.tlog_path) == pytest.approx(0.15, abs=0.01)
