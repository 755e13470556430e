"""A biased AHRS attitude is the AHRS's fault, not the accelerometer's (issue H3).

An attitude bias fires ``accel~gps.slow`` (accel, gps, ahrs: the expected specific
force is rotated with the AHRS attitude). The AHRS's rate checks (gyro~ahrs_rate…,
mag~ahrs_rotation) cannot see an attitude, and the attitude vote sat between 3σ
and 5σ: counting those as "the AHRS agrees elsewhere" named the healthy
accelerometer. ``voting.isolate`` now counts a quiet residual only for sources it
can see (``blind``) and none between the thresholds (``elevated``).
"""

from __future__ import annotations

import json

from companion.health.voting import isolate
from companion.replay import replay_log

from real_data import ALFA_TLOG, needs

SOURCES = {
    "accel~gps.slow": ("accel", "gps", "ahrs"),
    "gyro~ahrs_rate": ("gyro", "ahrs"),
    "gyro~ahrs_rate.slow": ("gyro", "ahrs"),
    "ahrs~ekf": ("ahrs", "ekf", "gyro", "accel", "gps"),
    "ekf~roll_track_rate": ("ekf", "gyro", "accel", "gps", "roll_track_rate"),
    "baro~gps_alt": ("baro", "gps"),
}
ESTIMATES = ("ekf", "roll_track_rate")
INDIRECT = ("ahrs~ekf", "ekf~roll_track_rate")


def test_rate_checks_do_not_vouch_for_the_ahrs_attitude():
    kw = dict(active=["accel~gps.slow"], available=SOURCES, estimates=ESTIMATES,
              indirect=INDIRECT)
    # without the distinction the two rate checks "exonerate" the AHRS: accel named
    assert isolate(SOURCES, **kw).sensor == "accel"
    blind = {"gyro~ahrs_rate": ("ahrs",), "gyro~ahrs_rate.slow": ("ahrs",)}
    # the quiet EKF-vs-estimator residual exonerates the accelerometer (through
    # the EKF, which levels on it); nothing that sees the attitude vouches for the AHRS
    iso = isolate(SOURCES, blind=blind, elevated=["ahrs~ekf"], **kw)
    assert iso.sensor == "ahrs", iso.reason


def test_an_elevated_residual_vouches_for_nobody():
    src = {"r1": ("a", "b"), "r2": ("a", "c"), "r3": ("b", "c")}
    assert isolate(src, ["r1"], src).sensor is None  # a and b each vouched once: tie
    # r2 at 4σ (between exit and enter) does not vouch for a: a has no quiet residual
    assert isolate(src, ["r1"], src, elevated=["r2"]).sensor == "a"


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
