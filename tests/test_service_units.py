"""Service parts that need no running service: config, payloads, dialect, send guard,
signing key checks, the systemd unit."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys

import pytest

from companion.channels import Channel, ChannelRegistry
from companion.config import ConfigError, config_from_mapping, load_config
from companion.core import Snapshot
from companion.health_types import SENSORS, HealthEvent, HealthState, SensorHealth
from companion.service import payloads as P
from test_service_helpers import REPO, free_port


# -- config -----------------------------------------------------------------------
def test_service_and_zenoh_defaults_are_the_documented_ones():
    c = load_config()
    assert c.service.component_id == 191 and c.service.system_id == 0
    assert c.service.heartbeat_rate_hz == 1.0 and c.service.attitude_rate_hz >= 10.0
    assert c.zenoh.listen == "tcp/127.0.0.1:7447" and c.zenoh.key_prefix == "companion"
    # the shipped example config is valid and spells out exactly the defaults
    example = load_config(REPO / "systemd" / "companion.toml")
    assert example.service == c.service and example.zenoh == c.zenoh
    assert (REPO / "examples" / "companion.toml").read_text() == (REPO / "systemd" / "companion.toml").read_text()


@pytest.mark.parametrize("data, needle", [
    ({"service": {"component_id": 0}}, "component_id"),
    ({"service": {"comp_id": 191}}, "comp_id: unknown key"),
    ({"service": {"attitude_rate_hz": "fast"}}, "attitude_rate_hz: expected a number"),
    ({"service": {"link_timeout_s": -1.0}}, "link_timeout_s"),
    ({"zenoh": {"key_prefix": "a/*"}}, "key_prefix"),
    ({"zenoh": {"enabled": 1}}, "enabled: expected true/false"),
])
def test_bad_config_names_the_key(data, needle):
    with pytest.raises(ConfigError, match=needle.replace("*", r"\*")):
        config_from_mapping(data)


def test_companion_run_exits_2_naming_the_bad_key(tmp_path, capsys):
    from companion.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text("[service]\nheartbeat_rate_hz = 0\n")
    assert main(["run", "--mavlink", f"udpin:127.0.0.1:{free_port()}", "--config", str(bad)]) == 2
    assert "heartbeat_rate_hz" in capsys.readouterr().err


# -- payloads ---------------------------------------------------------------------
def _registry(n):
    reg = ChannelRegistry()
    reg.add(Channel("roll", "rad", "virtual roll", "roll", "v_roll"))
    reg.add(Channel("pitch", "rad", "virtual pitch", "pitch", "v_pitch"))
    for i in range(n - 2):
        reg.add(Channel(f"est_{i}", "m_s", "x", None, f"e{i}" if i % 2 == 0 else None))
    return reg


def _snap(reg, health=None, events=()):
    values = {c.name: (0.1 * i if i % 3 else None) for i, c in enumerate(reg)}
    values["roll"], values["pitch"] = 0.2, -0.1
    return Snapshot(time_s=12.3456, log_time_s=0.0, values=values, labels={"roll_source": "ahrs"},
                    health=health or {s: SensorHealth(s, HealthState.OK) for s in SENSORS},
                    events=tuple(events), diagnostics={})


def test_health_bitmask_and_heartbeat_status():
    health = {s: SensorHealth(s, HealthState.OK) for s in SENSORS}
    assert P.health_bitmask(health) == 0
    assert P.system_status(health, link_ok=True) == P.MAV_STATE_ACTIVE
    health["gps"] = SensorHealth("gps", HealthState.FAILED)
    health["mag"] = SensorHealth("mag", HealthState.SUSPECT)
    health["baro"] = SensorHealth("baro", HealthState.RECOVERING)
    # two bits per sensor (imu, accel, gyro, mag, gps, airspeed, baro, ahrs): 1 suspect,
    # 2 failed, 3 recovering
    assert P.health_bitmask(health) == (1 << 2 * 3) | (2 << 2 * 4) | (3 << 2 * 6)
    assert P.system_status(health, link_ok=True) == P.MAV_STATE_CRITICAL
    assert P.system_status(health, link_ok=False) == P.MAV_STATE_STANDBY
    assert P.system_status(None, link_ok=False) == P.MAV_STATE_BOOT


def test_snapshot_pages_cover_every_channel_generically():
    reg = _registry(93)  # more than two messages' worth
    snap = _snap(reg)
    pages = P.snapshot_pages(reg, snap)
    assert [p["page"] for p in pages] == [0, 1, 2] and {p["page_count"] for p in pages} == {3}
    assert sum(p["count"] for p in pages) == 93
    names = [c.name for c in reg]
    for p in pages:
        for k in range(p["count"]):
            v = snap.values[names[p["first_channel"] + k]]
            got = p["values"][k]
            assert (math.isnan(got) if v is None else got == v)
        assert len(p["values"]) == 40 and all(math.isnan(x) for x in p["values"][p["count"]:])
    assert {p["layout_crc"] for p in pages} == {P.layout_crc(reg)}
    assert P.layout_crc(reg) != P.layout_crc(_registry(92))


def test_named_values_only_available_channels_with_short_names():
    reg = _registry(10)
    snap = _snap(reg)
    named = {n: (v, i) for n, v, i in P.named_values(reg, snap)}
    assert named["v_roll"] == (0.2, False)
    expected = {c.short for c in reg if c.short and snap.values[c.name] is not None}
    # no bit-mask channel in this registry: the service's own bitmask is added as int
    assert set(named) == expected | {"health"} and named["health"] == (0, True)
    assert all(len(n) <= 10 for n in named)
    reg.add(Channel("health_failed_mask", "1", "bit i: sensor i failed", None, "hlth_fail"))
    snap = _snap(reg)
    named = {n: (v, i) for n, v, i in P.named_values(reg, snap)}
    assert "health" not in named and named.get("hlth_fail", (None, True))[1] is True


def test_statustext_fits_and_ranks_severity():
    ev = HealthEvent(10.0, "airspeed", "failed", "stuck for 3.0 s while groundspeed changed a lot")
    sev, text = P.statustext(ev, "AR")
    assert sev == 3 and len(text) <= 50 and text.startswith("AR airspeed failed")
    assert P.statustext(HealthEvent(1.0, "gps", "ok", ""), "AR") == (6, "AR gps ok")


def test_rate_limiter_keeps_the_rate_without_drift():
    lim = P.RateLimiter(10.0)
    passed = [t for t in (i * 0.02 for i in range(500)) if lim.ready(t)]  # 50 Hz in, 10 s
    assert len(passed) == 100
    lim = P.RateLimiter(50.0)
    jittered = [i * 0.02 + (0.001 if i % 2 else -0.001) for i in range(100)]
    assert sum(lim.ready(t) for t in jittered) == 100  # epochs at the rate all pass


def test_rate_limiter_passes_a_link_jittered_stream_at_its_rate_and_caps_a_faster_one():
    import random
    rng = random.Random(5)
    # 50 Hz epochs jittered by up to ±30 % of the period (a real link): the 10 %
    # slack used before dropped 5 of these 1000
    jittered = [i * 0.02 + rng.uniform(-0.006, 0.006) for i in range(1000)]
    lim = P.RateLimiter(50.0)
    assert sum(lim.ready(t) for t in jittered) == 1000
    # a 200 Hz jittered stream limited to 50 Hz: one per slot, never more
    lim = P.RateLimiter(50.0)
    fast = sorted(i * 0.005 + rng.uniform(-0.0015, 0.0015) for i in range(2000))  # 10 s
    passed = [t for t in fast if lim.ready(t)]
    assert 499 <= len(passed) <= 501
    per_second = [sum(1 for t in passed if k <= t < k + 1) for k in range(1, 9)]
    assert all(49 <= n <= 51 for n in per_second), per_second


def test_zenoh_json_has_schema_and_no_nan():
    from companion.service.zenoh_feed import dumps
    import json

    reg = _registry(5)
    snap = _snap(reg)
    att = P.attitude_json(7, snap, (math.nan, 0.1, 0.2))
    assert att["schema"] == P.SCHEMA_VERSION and att["sysid"] == 7 and att["roll_rad"] == 0.2
    text = dumps({"a": math.nan, "b": [math.inf, 1.0]})
    assert json.loads(text) == {"a": None, "b": [None, 1.0]}
    # numpy scalars and float subclasses are cleaned too; keys become strings
    import numpy as np

    text = dumps({3: np.float64(math.nan), "c": (np.float64(2.5), -math.inf), "d": {"e": True, "f": None}})
    assert text == '{"3":null,"c":[2.5,null],"d":{"e":true,"f":null}}'
    est = P.estimates_json(7, snap)
    assert set(est["values"]) == {c.name for c in reg}


# -- dialect and the link -----------------------------------------------------------
def test_shipped_dialect_is_generated_from_the_xml():
    out = subprocess.run([sys.executable, "-m", "mavlink_bridge.dialect.generate", "--check"],
                         cwd=REPO, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr


def test_dialect_round_trip_and_compatibility_with_ardupilotmega():
    from mavlink_bridge import dialect
    from pymavlink.dialects.v20 import ardupilotmega as apm

    m = dialect.mavlink
    mav = m.MAVLink(None, srcSystem=1, srcComponent=191)
    page = P.snapshot_pages(_registry(5), _snap(_registry(5)))[0]
    buf = mav.companion_snapshot_encode(**page).pack(mav)
    decoded = m.MAVLink(None).parse_char(buf)
    assert decoded.get_type() == "COMPANION_SNAPSHOT" and decoded.get_msgId() == 42900
    assert decoded.values[0] == pytest.approx(0.2) and list(decoded.sensor_state) == page["sensor_state"]
    # every ArduPilot/common message keeps its id and CRC: a superset, not a fork
    for msg_id, cls in apm.mavlink_map.items():
        assert m.mavlink_map[msg_id].crc_extra == cls.crc_extra


def test_link_refuses_anything_that_commands_the_vehicle():
    from mavlink_bridge.link import ForbiddenMessage, MavLink

    link = MavLink(f"udpout:127.0.0.1:{free_port()}", system_id=1)
    try:
        mav = link.mav
        m = mav  # encoders
        arm = m.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)  # COMPONENT_ARM_DISARM
        with pytest.raises(ForbiddenMessage):
            link._send(arm)
        with pytest.raises(ForbiddenMessage):
            link._send(m.set_mode_encode(1, 1, 0))
        with pytest.raises(ForbiddenMessage):
            link._send(m.param_set_encode(1, 1, b"ARMING_CHECK", 0, 9))
        assert link.request_message_intervals(1, 1, 3, 50.0, 10.0) > 0
        assert link.send_heartbeat(4)
    finally:
        link.close()


def test_euler_quaternion_round_trip():
    from mavlink_bridge.decode import euler_from_quaternion
    from mavlink_bridge.link import euler_to_quaternion

    for roll, pitch, yaw in ((0.3, -0.2, 1.0), (-1.2, 0.7, 5.5), (0.0, 0.0, 0.0)):
        q = euler_to_quaternion(roll, pitch, yaw)
        assert sum(x * x for x in q) == pytest.approx(1.0)
        r2, p2, y2 = euler_from_quaternion(*q)
        assert (r2, p2) == pytest.approx((roll, pitch)) and math.remainder(y2 - yaw, 2 * math.pi) == pytest.approx(0, abs=1e-9)


def test_signing_key_must_be_private_and_well_formed(tmp_path):
    from mavlink_bridge.link import SigningKeyError, load_signing_key

    key = tmp_path / "signing.key"
    key.write_text("ab" * 32 + "\n")
    key.chmod(0o644)
    with pytest.raises(SigningKeyError, match="chmod 600"):
        load_signing_key(key)
    key.chmod(0o600)
    assert load_signing_key(key) == bytes.fromhex("ab" * 32)
    raw = tmp_path / "raw.key"
    raw.write_bytes(os.urandom(32))
    raw.chmod(0o400)
    assert len(load_signing_key(raw)) == 32
    short = tmp_path / "short.key"
    short.write_text("abcd")
    short.chmod(0o600)
    with pytest.raises(SigningKeyError, match="64 hex characters"):
        load_signing_key(short)
    with pytest.raises(SigningKeyError, match="cannot read"):
        load_signing_key(tmp_path / "missing.key")


def test_serial_url_split():
    from mavlink_bridge.link import split_serial

    assert split_serial("/dev/ttyAMA0,921600") == ("/dev/ttyAMA0", 921600)
    assert split_serial("udpin:0.0.0.0:14550") == ("udpin:0.0.0.0:14550", None)
    with pytest.raises(ValueError, match="baud"):
        split_serial("/dev/ttyUSB0,fast")


# -- systemd ------------------------------------------------------------------------
def test_systemd_unit_verifies(tmp_path):
    if shutil.which("systemd-analyze") is None:
        pytest.skip("systemd-analyze is not installed on this machine")
    text = (REPO / "systemd" / "companion.service").read_text()
    assert "Type=notify" in text and "WatchdogSec=" in text and "Restart=on-failure" in text
    assert "User=companion" in text and "ProtectSystem=strict" in text
    # verify checks that ExecStart exists: point it at this Python for the check
    unit = tmp_path / "companion.service"
    unit.write_text(text.replace("/opt/companion/venv/bin/companion", f"{sys.executable} -m companion.cli"))
    out = subprocess.run(["systemd-analyze", "verify", str(unit)], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert "companion.service" not in out.stderr, out.stderr  # no warnings about our unit


# -- engine logic with a recording link ------------------------------------------------
class _RecordingLink:
    """Duck-typed MavLink that records what the engine asks it to send."""

    def __init__(self):
        self.calls = []
        self.system_id = 0
        self.counters = {}
        self.signing = False

    ready = property(lambda self: self.system_id > 0)

    def set_system_id(self, sysid):
        self.system_id = sysid

    def batch(self):
        import contextlib

        return contextlib.nullcontext()

    def __getattr__(self, name):
        if name.startswith(("send_", "request_")):
            return lambda *a, **k: self.calls.append((name, a)) or 1
        raise AttributeError(name)


def _engine(**service):
    import dataclasses

    from companion.service.engine import Engine

    cfg = load_config()
    cfg = dataclasses.replace(cfg, service=dataclasses.replace(cfg.service, **service))
    link = _RecordingLink()
    return Engine(cfg, link=link), link


def _msg(mav, encoded, src):
    from mavlink_bridge import dialect

    mav.srcSystem, mav.srcComponent = src
    return dialect.mavlink.MAVLink(None).parse_char(encoded.pack(mav))


def test_engine_identity_streams_and_ardupilot_fallback():
    from mavlink_bridge import dialect

    m = dialect.mavlink
    mav = m.MAVLink(None)
    engine, link = _engine()
    gcs = _msg(mav, mav.heartbeat_encode(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0), (255, 190))
    engine.on_message(gcs, 0.0)
    assert engine.target_system is None and not link.calls  # a GCS is not the vehicle
    hb = _msg(mav, mav.heartbeat_encode(m.MAV_TYPE_FIXED_WING, m.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4), (7, 1))
    engine.on_message(hb, 0.1)
    assert (engine.target_system, engine.sysid, link.system_id) == (7, 7, 7)
    assert [c[0] for c in link.calls] == ["request_message_intervals"]
    denied = _msg(mav, mav.command_ack_encode(m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAV_RESULT_DENIED), (7, 1))
    engine.on_message(denied, 0.2)
    engine.tick(1.0)
    assert "request_data_streams" not in [c[0] for c in link.calls]  # still waiting for acks
    engine.tick(2.5)
    assert "request_data_streams" in [c[0] for c in link.calls]  # refused: ArduPilot fallback
    assert ("send_heartbeat", (P.MAV_STATE_BOOT,)) in link.calls  # no output yet: BOOT


def test_ack_verdict_waits_for_queued_input():
    """review19b finding 5: acks still queued behind a long batch are read before the
    timeout's verdict, so an accepting ArduPilot gets no needless REQUEST_DATA_STREAM."""
    from mavlink_bridge import dialect

    m = dialect.mavlink
    mav = m.MAVLink(None)
    engine, link = _engine()
    hb = _msg(mav, mav.heartbeat_encode(m.MAV_TYPE_FIXED_WING, m.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4), (7, 1))
    engine.on_message(hb, 0.0)
    engine.tick(2.5, backlog=True)  # past the timeout, but input is still queued
    assert "request_data_streams" not in [c[0] for c in link.calls]
    ok = _msg(mav, mav.command_ack_encode(m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAV_RESULT_ACCEPTED), (7, 1))
    engine.on_message(ok, 2.6)  # the recording link reports one request sent
    engine.tick(2.7)
    assert "request_data_streams" not in [c[0] for c in link.calls]  # accepted: no fallback
    engine2, link2 = _engine()
    engine2.on_message(hb, 0.0)
    engine2.tick(3.0, backlog=True)
    assert "request_data_streams" not in [c[0] for c in link2.calls]
    engine2.tick(4.1, backlog=True)  # a backlog that never clears: judged one timeout later
    assert "request_data_streams" in [c[0] for c in link2.calls]
    engine3, link3 = _engine()
    engine3.on_message(hb, 0.0)
    denied = _msg(mav, mav.command_ack_encode(m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAV_RESULT_DENIED), (7, 1))
    engine3.on_message(denied, 0.5)
    engine3.tick(2.1, backlog=True)  # a refusal decides it: no waiting for the backlog
    assert "request_data_streams" in [c[0] for c in link3.calls]


def test_engine_px4_accepted_and_target_filter():
    from mavlink_bridge import dialect

    m = dialect.mavlink
    mav = m.MAVLink(None)
    engine, link = _engine(target_system=3)
    other = _msg(mav, mav.heartbeat_encode(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, 0, 0, 4), (2, 1))
    engine.on_message(other, 0.0)
    assert engine.target_system == 3 and engine.target_component is None  # not ours
    px4 = _msg(mav, mav.heartbeat_encode(m.MAV_TYPE_FIXED_WING, m.MAV_AUTOPILOT_PX4, 0, 0, 4), (3, 1))
    engine.on_message(px4, 0.1)
    assert engine.link_state()["autopilot"] == "px4"
    ok = _msg(mav, mav.command_ack_encode(m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAV_RESULT_ACCEPTED), (3, 1))
    engine.on_message(ok, 0.2)
    engine.tick(2.15)  # ack deadline passed, link still fresh (1.95 s of silence)
    assert engine.link_ok and "request_data_streams" not in [c[0] for c in link.calls]
    engine.tick(5.0)  # silent for > link_timeout_s: stale
    assert not engine.link_ok and P.system_status(engine.health, engine.link_ok) in (
        P.MAV_STATE_BOOT, P.MAV_STATE_STANDBY)


def test_journal_format_keeps_severity(monkeypatch):
    import logging

    from companion.service.cli import JournalFormatter, use_journal_format

    fmt = JournalFormatter("%(levelname)s %(name)s: %(message)s")
    rec = logging.LogRecord("companion.service", logging.WARNING, __file__, 1, "link lost\nsecond", None, None)
    assert fmt.format(rec) == "<4>WARNING companion.service: link lost\n<4>second"
    monkeypatch.delenv("JOURNAL_STREAM", raising=False)
    assert use_journal_format() is False


def test_zenoh_config_from_file_and_localhost_default():
    from companion.service.zenoh_feed import zenoh_config

    conf = zenoh_config(str(REPO / "examples" / "zenoh-peer-localhost.json5"), "")
    assert "127.0.0.1" in conf.get_json("listen/endpoints")
    conf = zenoh_config(None, "tcp/127.0.0.1:17999")
    assert conf.get_json("mode") == '"peer"'
    assert conf.get_json("scouting/multicast/enabled") == "false"
    assert "tcp/127.0.0.1:17999" in conf.get_json("listen/endpoints")


def test_main_loop_profile_to_an_unwritable_file_is_logged_not_raised(tmp_path, caplog, monkeypatch):
    # dump() runs in the service's shutdown path: an exception there skipped the
    # engine's close and the process hung on its threads (found with
    # bench_service_latency --profile DIR for a DIR that did not exist)
    import signal

    from companion.service import runtime

    previous = signal.getsignal(signal.SIGUSR1)
    monkeypatch.setenv("COMPANION_PROFILE", str(tmp_path / "missing" / "main.pstats"))
    try:
        profiler = runtime._MainLoopProfiler.from_env()
        profiler._start(signal.SIGUSR1, None)
        sum(range(1000))
        with caplog.at_level("ERROR", logger="companion.service"):
            profiler.dump()
    finally:
        signal.signal(signal.SIGUSR1, previous)
    assert not (tmp_path / "missing").exists()
    assert any("cannot write" in r.getMessage() for r in caplog.records)
    # and a writable one gets the stats
    good = runtime._MainLoopProfiler(str(tmp_path / "main.pstats"))
    try:
        good._start(signal.SIGUSR1, None)
        good.dump()
    finally:
        signal.signal(signal.SIGUSR1, previous)
    assert (tmp_path / "main.pstats").stat().st_size > 0
