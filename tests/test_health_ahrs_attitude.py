"""A biased AHRS attitude is the AHRS's fault, not the accelerometer's (issue H3).

An attitude bias fires ``accel~gps.slow`` (accel, gps, ahrs: the expected specific
force is rotated with the AHRS attitude). The AHRS's rate checks (gyro~ahrs_rate…,
mag~ahrs_rotation) cannot see an attitude, and the attitude vote sat between 3σ
and 5σ: counting those as "the AHRS agrees elsewhere" named the healthy
accelerometer. ``voting.isolate`` now counts a quiet residual only for sources it
can see (the rate checks name ``ahrs_rate``) and none between the thresholds
(``elevated``), which also narrow the candidates.
"""

from __future__ import annotations

import json

from companion.health.voting import isolate, isolate_with_prior
from companion.replay import replay_log

from real_data import ALFA_TLOG, needs

SOURCES = {  # (ALFA 10 Hz log, 30 s after an 11.5° AHRS attitude bias; sources normalised)
    "accel~gps.slow": ("accel", "gps", "ahrs", "ahrs_rate"),
    "accel~gps": ("accel", "gps", "ahrs", "ahrs_rate"),
    "gyro~ahrs_rate": ("gyro", "ahrs", "ahrs_rate"),
    "gyro~ahrs_rate.slow": ("gyro", "ahrs", "ahrs_rate"),
    "ahrs~ekf": ("ahrs", "ahrs_rate", "ekf", "gyro", "accel", "gps"),
    "ahrs~roll_track_rate": ("ahrs", "ahrs_rate", "roll_track_rate", "gps"),
    # the EKF (which levels on the accelerometer) agrees with the estimators
    "ekf~roll_track_rate": ("ekf", "gyro", "accel", "gps", "roll_track_rate"),
    "ekf~pitch_fpa_aoa": ("ekf", "gyro", "accel", "gps", "pitch_fpa_aoa", "airspeed"),
    "baro~gps_alt": ("baro", "gps"),
}
ESTIMATES = ("ekf", "roll_track_rate", "pitch_fpa_aoa")
INDIRECT = ("ahrs~ekf", "ahrs~roll_track_rate", "ekf~roll_track_rate", "ekf~pitch_fpa_aoa")
KW = dict(active=["accel~gps.slow"], available=SOURCES, estimates=ESTIMATES, indirect=INDIRECT)


def test_rate_checks_do_not_vouch_for_the_ahrs_attitude():
    # as on main: the rate checks name the AHRS as a whole, and "exonerate" it
    assert isolate(SOURCES, **KW).sensor == "accel"
    # the rate checks see the AHRS's rates (ahrs_rate) only; ahrs~ekf at 3.9σ
    # vouches for nobody: the AHRS is the candidate with the least in its favour
    src = dict(SOURCES, **{n: ("gyro", "ahrs_rate") for n in ("gyro~ahrs_rate",
                                                              "gyro~ahrs_rate.slow")})
    iso = isolate(src, elevated=["ahrs~ekf"], **KW)
    assert iso.sensor == "ahrs", iso.reason


def test_an_elevated_residual_vouches_for_nobody_and_narrows_the_candidates():
    src = {"r1": ("a", "b"), "r2": ("a", "c"), "r3": ("b", "c")}
    assert isolate(src, ["r1"], src).sensor is None  # a and b each vouched once: tie
    # r2 at 4σ (between exit and enter): a explains it, b does not
    assert isolate(src, ["r1"], src, elevated=["r2"]).sensor == "a"
    assert isolate(src, ["r1"], src, elevated=["r3"]).sensor == "b"


def test_a_failed_sensor_keeps_the_residuals_it_explains():
    src = {"r1": ("a", "b"), "r2": ("b", "c"), "r3": ("a", "c")}
    iso, found = isolate_with_prior(src, ["r1"], src, (), ["a"], elevated=["r2"])
    assert iso.sensor == "b" and found[0][0] == "b"  # only doubted: the first pass rules
    iso, found = isolate_with_prior(src, ["r1"], src, (), ["a"], elevated=["r2"],
                                    failed={"a": ["r1", "r3"]})
    assert found == [("a", ["r1"], "r1 still inconsistent (a failed)")]


def test_a_failed_sensor_does_not_absorb_a_residual_it_did_not_fail_for():
    """review21c: the AHRS failed (for its attitude: accel~gps); a later gyro bias
    fires the gyro~ahrs_rate pair. Main kept them for the failed AHRS (the gyro was
    never flagged; real 10 Hz log: virtual roll 13.2° RMS vs 9.7° without the fault)."""
    src = {"gyro~ahrs_rate": ("gyro", "ahrs_rate", "imu"),
           "gyro~ahrs_rate.slow": ("gyro", "ahrs_rate", "imu"),
           "mag~ahrs_rotation": ("mag", "ahrs_rate"),
           "accel~gps": ("accel", "gps", "ahrs", "ahrs_rate", "imu")}
    active = ["gyro~ahrs_rate", "gyro~ahrs_rate.slow"]
    doubted = ["ahrs", "ahrs_rate"]
    failed = {"ahrs": ["accel~gps"], "ahrs_rate": ["accel~gps"]}
    iso, found = isolate_with_prior(src, active, src, (), doubted, (), ("imu",), (), failed)
    assert [f[0] for f in found] == ["gyro"], found
    # the residuals it did fail for stay its own
    failed = {"ahrs": active, "ahrs_rate": active}
    iso, found = isolate_with_prior(src, active, src, (), doubted, (), ("imu",), (), failed)
    assert [f[0] for f in found] == ["ahrs_rate"], found


@needs(ALFA_TLOG)
def test_real_log_ahrs_bias_fails_the_ahrs_not_the_accelerometer(tmp_path):
    summary = replay_log(ALFA_TLOG, tmp_path, ["ahrs:bias=0.2@40"])
    events = [json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]
    failed = {e["sensor"] for e in events if e["state"] == "failed"}
    # main: accel failed at 72 s ("accel is common to all; ahrs, gps, imu agree
    # elsewhere"), the AHRS stayed ok and the virtual roll followed it (9.9° RMS)
    assert "ahrs" in failed and "accel" not in failed, events
    # the AHRS is not let back while the bias lasts (to the end of the log)
    last_ahrs = [e["state"] for e in events if e["sensor"] == "ahrs"][-1]
    assert last_ahrs == "failed"
    assert not summary["component_errors"]


def test_a_timeout_alone_ends_when_the_data_returns():
    """Issue H4: a stream that stopped and came back is the same sensor, fresh: no
    probation (main: failed -> recovering after 2 s -> ok after 10 s more)."""
    from companion.health.state import Finding, SensorStateMachine
    from companion.health_types import HealthState

    m = SensorStateMachine("gps")
    m.step(0.0, True, [])
    lost = [Finding("timeout", True, "no gps data for 0.4 s")]
    assert m.step(1.0, True, lost)[0] is HealthState.FAILED
    assert m.step(1.1, True, lost) is None
    assert m.step(2.0, True, []) == (HealthState.OK, "data back after a timeout, valid")
    # a second loss within the flap window takes the slow path (an intermittent stream)
    assert m.step(3.0, True, lost)[0] is HealthState.FAILED
    assert m.step(3.1, True, []) is None
    assert m.step(5.2, True, [])[0] is HealthState.RECOVERING
    # another finding while failed (stuck on return) also takes the slow path
    m = SensorStateMachine("baro")
    m.step(0.0, True, [])
    m.step(1.0, True, lost)
    m.step(1.5, True, [Finding("stale", True, "stuck")])
    assert m.step(2.0, True, []) is None and m.state is HealthState.FAILED


def test_a_dropout_while_suspect_or_recovering_keeps_the_slow_path():
    """review21c (sm_cases C, sm_case_d): the timeout fast path must not clear a fault
    that was being judged when the stream stopped."""
    from companion.health.state import Finding, SensorStateMachine
    from companion.health_types import HealthState

    lost = [Finding("timeout", True, "no gps data")]
    bad = [Finding("inconsistent", False, "gps~x residual 6σ")]
    # SUSPECT for an inconsistency, then a 1 s dropout: main went back to OK at once
    m = SensorStateMachine("gps")
    m.step(0.0, True, [])
    for k in range(25):
        m.step(1.0 + k / 10, True, bad)
    assert m.state is HealthState.SUSPECT
    assert m.step(3.5, True, lost)[0] is HealthState.FAILED
    assert m.step(4.5, True, []) is None and m.state is HealthState.FAILED
    # RECOVERING from a residual failure over 120 s old, then a 1 s dropout
    m = SensorStateMachine("gps")
    m.step(0.0, True, [])
    for k in range(1300):
        m.step(1.0 + k / 10, True, bad)
    for k in range(40):
        m.step(131.0 + k / 10, True, [])
    assert m.state is HealthState.RECOVERING
    assert m.step(135.0, True, lost)[0] is HealthState.FAILED
    assert m.step(136.0, True, []) is None and m.state is HealthState.FAILED


def test_an_early_flap_does_not_cost_the_flight_the_fast_path():
    """review21c (sm_cases B): ``flaps`` never decayed, so two losses at 10 s and
    13 s sent a single 1 s loss 2000 s later through the 2 s + 20 s probation."""
    from companion.health.state import Finding, SensorStateMachine
    from companion.health_types import HealthState

    lost = [Finding("timeout", True, "no gps data")]
    m = SensorStateMachine("gps")
    m.step(0.0, True, [])
    for start in (10.0, 13.0):
        m.step(start, True, lost)
        m.step(start + 1.0, True, [])
    assert m.flaps == 1
    for k in range(100, 2000, 10):
        m.step(float(k), True, [])
    assert m.state is HealthState.OK
    assert m.step(2000.0, True, lost)[0] is HealthState.FAILED
    assert m.flaps == 0
    assert m.step(2001.0, True, []) == (HealthState.OK, "data back after a timeout, valid")


def test_a_weak_residual_does_not_vouch_for_the_source_it_sees_weakly():
    """``weak_for`` (checks_air: airspeed~gps_wind sees the AHRS heading only through
    the wind triangle): quiet, it vouches for the others it compares, not for that one."""
    from companion.health.component import HealthMonitor

    assert HealthMonitor().checks.weak.get("airspeed~gps_wind") == ("ahrs",)
    src = {"r1": ("a", "b"), "r2": ("a", "c")}
    assert isolate(src, ["r1"], src).sensor == "b"  # quiet r2 vouches for a
    iso = isolate(src, ["r1"], src, weak={"r2": ("a",)})
    assert iso.sensor is None and "cannot tell a / b apart" in iso.reason


@needs(ALFA_TLOG)
def test_real_log_a_gyro_fault_after_a_failed_ahrs_is_flagged(tmp_path):
    """review21c: with the AHRS failed for its attitude bias, a gyro bias from 70 s
    was absorbed by the failed AHRS (gyro~ahrs_rate involves it): never flagged."""
    summary = replay_log(ALFA_TLOG, tmp_path, ["ahrs:bias=0.3@40", "gyro:bias=0.1@70"])
    t0 = summary["log_start_time_boot_s"]
    events = [json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]
    late = [e for e in events if e["state"] == "failed" and e["sensor"] in ("gyro", "imu")
            and e["time_boot_s"] - t0 > 70.0]
    assert late, [(round(e["time_boot_s"] - t0, 1), e["sensor"], e["state"]) for e in events]
