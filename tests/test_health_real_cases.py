"""Issue 14 regressions, each built from data at hand: a long loiter (AHRS range),
absent sensors (the real 10 Hz log with its magnetometer fields zeroed, the 2.5 Hz
ALFA flights without airspeed/baro/mag), a real rudder failure (coordinated-turn
model broken) and a multicopter-like stream at rest at 1-3 Hz with jittered gaps."""

import json
import math

import numpy as np
import pytest

from companion.config import load_config
from companion.core import Core
from companion.health import HealthMonitor
from companion.health.models import COORDINATED
from companion.health.voting import isolate
from companion.health_types import SENSORS
from companion.chain import SampleChain
from companion.samples import (AirDataSample, AttitudeSample, GpsSample, ImuSample, MagSample,
                               VehicleSample)
from real_data import ALFA_TLOG, REAL_DIR, require

ALFA_2HZ = REAL_DIR / "alfa_2hz"


def decoded(path, edit=None):
    """Samples of a real log, through the project's decoder (``edit(msg)`` may
    change a pymavlink message before it is decoded)."""
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log

    decoder, out = Decoder(), []
    source = open_log(require(path))
    for msg, log_time in source:
        if edit is not None:
            edit(msg)
        out.extend(decoder.decode(msg, log_time))
    source.close()
    return out


def replay(samples):
    chain = SampleChain(load_config())
    snaps = []
    for s in samples:
        snaps.extend(chain.push(s))
    snaps.extend(chain.flush())
    return chain, snaps


def events_of(snaps):
    return [e for s in snaps for e in s.events]


def alarms_of(snaps):
    return [e for e in events_of(snaps) if e.state in ("suspect", "failed")]


# ---------------------------------------------------------------- 1. long loiter
def loiter(turns=8.0, rate=0.3, hz=10.0, bad_roll_at=None):
    out, t, yaw = [], 100.0, 0.0
    rng = np.random.default_rng(1)
    while yaw < turns * 2 * math.pi:
        roll = 0.4 + rng.normal(0, 0.003)
        if bad_roll_at is not None and bad_roll_at <= t < bad_roll_at + 0.35:
            roll = 4.0  # beyond ±π: a corrupted attitude
        wrapped = (yaw + math.pi) % (2 * math.pi) - math.pi  # ArduPilot sends −π…π
        out.append(AttitudeSample(t, t, roll, rng.normal(0, 0.003), wrapped,
                                  (0.0, 0.0, rate), "ATTITUDE"))
        t += 1.0 / hz
        yaw += rate / hz
    return out


def test_long_loiter_keeps_the_ahrs_in_range():
    core = Core([HealthMonitor()])
    snaps = [x for s in loiter() if (x := core.push(s)) is not None]
    assert snaps[-1].time_s - snaps[0].time_s > 8 * 2 * math.pi / 0.3 - 1  # 8 full turns
    assert [e for e in events_of(snaps) if e.sensor == "ahrs" and e.state != "ok"] == []


def test_an_attitude_out_of_physical_range_still_fails_the_ahrs():
    core = Core([HealthMonitor()])
    snaps = [x for s in loiter(turns=2, bad_roll_at=130.0) if (x := core.push(s)) is not None]
    failed = [e for e in events_of(snaps) if e.sensor == "ahrs" and e.state == "failed"]
    assert failed and "out of physical range" in failed[0].reason
    assert 130.0 <= failed[0].time_s < 131.0


# ---------------------------------------------------------------- 2. absent sensors
def _zero_mag(msg):
    if msg.get_type() in ("RAW_IMU", "SCALED_IMU2", "SCALED_IMU3"):
        msg.xmag = msg.ymag = msg.zmag = 0


def test_real_log_with_zeroed_magnetometer_reports_it_absent_never_failed():
    chain, snaps = replay(decoded(ALFA_TLOG, _zero_mag))
    mag = [e for e in events_of(snaps) if e.sensor == "mag"]
    assert [e.state for e in mag] == ["absent"]
    assert alarms_of(snaps) == []  # nothing else is blamed for the missing compass
    bit = 1 << SENSORS.index("mag")
    late = [s for s in snaps if s.time_s > mag[0].time_s]
    assert late and all(s.health["mag"].state.value == "absent" for s in late)
    assert all(int(s.values["health_absent_mask"]) & bit for s in late)
    assert not any(int(s.values["health_failed_mask"]) & bit for s in late)
    assert not any(int(s.values["health_present_mask"]) & bit for s in late)
    assert json.loads(json.dumps(mag[0].to_json()))["state"] == "absent"  # events.jsonl


@pytest.mark.parametrize("name", ["alfa_no_failure__2018-09-11-14-41-38.tlog",
                                  "alfa_ailerons__2018-10-05-14-37-22_2.tlog"])
def test_2hz_flights_without_airspeed_baro_mag_report_them_absent(name):
    chain, snaps = replay(decoded(ALFA_2HZ / name))
    absent = {e.sensor for e in events_of(snaps) if e.state == "absent"}
    assert absent == {"mag", "airspeed", "baro"}
    assert alarms_of(snaps) == []
    last = snaps[-1]
    assert int(last.values["health_failed_mask"]) == 0
    want = sum(1 << SENSORS.index(s) for s in absent)
    assert int(last.values["health_absent_mask"]) == want


# ---------------------------------------------------------------- 3. rudder failure
def test_real_rudder_failure_breaks_the_coordinated_turn_model_not_the_ahrs():
    path = ALFA_2HZ / "alfa_rudder__2018-09-11-15-06-34_2.tlog"
    meta = json.loads(require(path.with_suffix(".meta.json")).read_text())
    chain, snaps = replay(decoded(path))
    assert alarms_of(snaps) == []  # was: AHRS 'failed' 6 s into the failure
    onset = meta["boot0_s"] + meta["failure_onset_s"]
    models = [(s.time_s, s.diagnostics["health_models"]) for s in snaps]
    before = [m for t, m in models if t < onset]
    after = [m for t, m in models if onset + 2.0 < t < onset + 10.0]
    assert all(m["coordinated"] for m in before)
    assert after and not any(m["coordinated"] for m in after)
    # while it is broken, no residual through a coordinated-turn estimator is judged
    # (one that fired just before the gate closed names the model, not a sensor)
    for s in snaps:
        if not s.diagnostics["health_models"]["coordinated"]:
            for name, st in s.diagnostics["health_checks"].items():
                if "roll_yaw_rate" in name or "roll_track_rate" in name:
                    assert not st.available, (s.time_s, name)
                    assert COORDINATED in st.sources


def test_isolation_names_the_model_when_only_its_residuals_fire():
    # ahrs~roll_track_rate and ahrs~roll_yaw_rate fire, everything else that checks
    # the AHRS (EKF, gravity, gyro rates) is quiet: the model, not the AHRS
    sources = {"ahrs~roll_track_rate": ("ahrs", "roll_track_rate", COORDINATED, "gps"),
               "ahrs~roll_yaw_rate": ("ahrs", "roll_yaw_rate", COORDINATED, "imu", "gyro"),
               "ahrs~ekf": ("ahrs", "ekf", "gyro", "accel", "gps"),
               "ahrs~pitch_gravity": ("ahrs", "pitch_gravity", "imu", "accel", "gyro"),
               "gyro~ahrs_rate": ("gyro", "ahrs")}
    estimates = {"ekf", COORDINATED, "roll_track_rate", "roll_yaw_rate", "pitch_gravity"}
    active = ["ahrs~roll_track_rate", "ahrs~roll_yaw_rate"]
    iso = isolate(sources, active, sources, estimates, indirect=[n for n in sources if n != "gyro~ahrs_rate"])
    assert iso.sensor == COORDINATED
    # and an AHRS fault that also fires ahrs~ekf is still the AHRS
    iso = isolate(sources, active + ["ahrs~ekf"], sources, estimates)
    assert iso.sensor == "ahrs"


# ---------------------------------------------------------------- 4. copter at rest
def copter_at_rest(duration=300.0, seed=3):
    """A multicopter on the ground: HEARTBEAT type 2, IMU ~3 Hz, ATTITUDE 1-3 Hz,
    GPS and baro ~1 Hz, all with jittered gaps up to 1.3 s; the baro reading is
    constant (a quantised sensor at rest), the magnetometer quantised to 1 mG."""
    rng = np.random.default_rng(seed)
    out = []

    def stream(period_lo, period_hi, make):
        t = 100.0 + rng.uniform(0, 0.3)
        while t < 100.0 + duration:
            out.append(make(t))
            t += rng.uniform(period_lo, period_hi)

    stream(1.0, 1.0, lambda t: VehicleSample(t, t, 1, 1, 2, 3, 81, 3))
    stream(0.25, 0.45, lambda t: ImuSample(
        t, t, tuple(rng.normal(0, 0.05, 3) + (0.0, 0.0, -9.80665)),
        tuple(rng.normal(0, 0.002, 3)), 0, "RAW_IMU"))
    stream(0.33, 1.3, lambda t: AttitudeSample(t, t, 0.01 + rng.normal(0, 0.001),
                                               -0.02 + rng.normal(0, 0.001),
                                               1.0 + rng.normal(0, 0.002),
                                               tuple(rng.normal(0, 0.002, 3)), "ATTITUDE"))
    stream(0.33, 1.0, lambda t: MagSample(
        t, t, tuple(np.round(np.array((0.21, 0.02, 0.42)) + rng.normal(0, 0.0005, 3), 3)),
        0, "RAW_IMU"))
    stream(0.8, 1.3, lambda t: GpsSample(
        t, t, 3, lat_rad=0.7 + rng.normal(0, 3e-8), lon_rad=0.14 + rng.normal(0, 3e-8),
        alt_msl_m=300.0 + rng.normal(0, 0.5), vel_ned_m_s=tuple(rng.normal(0, 0.05, 3)),
        ground_speed_m_s=0.05, course_rad=None, h_acc_m=1.5, v_acc_m=2.5, satellites=12,
        source="GPS_RAW_INT"))
    stream(0.8, 1.3, lambda t: AirDataSample(t, t, static_pressure_pa=97_700.0,
                                             temperature_k=290.0, source="SCALED_PRESSURE"))
    return sorted(out, key=lambda s: s.time_s)


def test_copter_at_rest_on_a_low_rate_link_raises_no_failure():
    chain, snaps = replay(copter_at_rest())
    assert snaps[-1].time_s - snaps[0].time_s > 250
    assert alarms_of(snaps) == []  # no "baro stuck" at rest, no 1.0-1.3 s timeouts
    link = [e for e in events_of(snaps) if e.sensor == "link"]
    assert len(link) == 1 and link[0].state == "low_rate"  # reported once, as the link
    assert "gps" in link[0].reason
    models = snaps[-1].diagnostics["health_models"]
    assert models["fixed_wing"] is False and models["mav_type"] == 2
    for s in snaps[-50:]:  # fixed-wing physics checks are off
        for name, st in s.diagnostics["health_checks"].items():
            if name == "airspeed~gps_wind" or "roll_" in name or "pitch_" in name:
                assert not st.available, name
    assert snaps[-1].health["baro"].state.value == "ok"
    assert snaps[-1].health["airspeed"].state.value == "absent"


def test_a_lost_stream_on_a_low_rate_link_still_times_out():
    samples = [s for s in copter_at_rest(duration=200.0)
               if not (isinstance(s, AirDataSample) and s.time_s > 250.0)]
    chain, snaps = replay(samples)
    baro = [e for e in alarms_of(snaps) if e.sensor == "baro"]
    assert baro and baro[0].state == "failed" and "no baro data" in baro[0].reason
    assert 250.0 < baro[0].time_s < 250.0 + 1.3 + 3.0  # after its own (jittered) timeout
