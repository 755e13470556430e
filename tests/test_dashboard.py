"""``companion dashboard``: the fleet model, its table, and the real Zenoh path
(the service's own ZenohFeed publishing, the dashboard subscribing, on loopback)."""

from __future__ import annotations

import io
import socket
import json
import subprocess
import sys
import threading
import time

import pytest
from rich.console import Console

from companion.dashboard.model import (TRACE_S, FleetState, fleet_summary, needs_attention,
                                       trace_points, worst_first)
from companion.dashboard.render import render
from companion.health_types import HealthEvent, HealthState, SensorHealth
from companion.service import payloads
from test_service_helpers import env, free_port

LINK = {"connected": True, "age_s": 0.1, "target_system": 7, "autopilot": "ardupilot"}
LOST = {"connected": False, "age_s": 11.0, "target_system": 7, "autopilot": "ardupilot"}
SOURCES = {"roll_source": "ahrs", "pitch_source": "ahrs", "heading_source": "ahrs"}


def attitude(sysid, roll=0.2, sources=SOURCES, t=12.0):
    return {"schema": 1, "sysid": sysid, "time_boot_s": t, "roll_rad": roll, "pitch_rad": 0.0,
            "heading_rad": 1.0, "rates_rad_s": [0, 0, 0], "sources": dict(sources)}


def health(failed=(), suspect=()):
    def one(name):
        if name in failed:
            return SensorHealth(name, HealthState.FAILED, 0.0, (), "no data for 1.2 s")
        if name in suspect:
            return SensorHealth(name, HealthState.SUSPECT, 0.5, (), "disagrees with its estimate")
        return SensorHealth(name, HealthState.OK, 1.0, (), "data received and valid")
    return {name: one(name) for name in ("imu", "gps", "airspeed", "ahrs")}


def text_of(state, now, stale=3.0) -> str:
    console = Console(file=io.StringIO(), width=200, record=True)
    console.print(render(state, now, stale))
    return console.export_text()


def test_health_attitude_and_events_payloads_of_the_service_fill_the_model():
    state = FleetState()
    h = payloads.health_json(7, health(failed=("ahrs",)), None, LINK)
    assert state.on_payload("health", json.dumps(h).encode(), now_s=100.0)
    att = {"schema": 1, "sysid": 7, "time_boot_s": 12.0, "roll_rad": 0.1, "pitch_rad": -0.05,
           "heading_rad": -0.2, "rates_rad_s": [0, 0, 0], "sources": {}}
    assert state.on_payload("attitude", json.dumps(att), now_s=100.1)
    ev = payloads.event_json(7, HealthEvent(11.5, "ahrs", "failed", "no ahrs data for 1.00 s"))
    assert state.on_payload("events", json.dumps(ev), now_s=100.2)
    v = state.vehicles[7]
    assert v.sensors["ahrs"].state == "failed" and v.sensors["gps"].state == "ok"
    assert v.worst_state() == "failed"
    assert v.bitmask == payloads.health_bitmask(health(failed=("ahrs",)))
    roll, pitch, hdg = v.attitude_deg
    assert roll == pytest.approx(5.7296, abs=1e-3) and pitch == pytest.approx(-2.8648, abs=1e-3)
    assert hdg == pytest.approx(360.0 - 11.459, abs=1e-3)  # degrees at the edge, 0-360
    assert v.events[-1]["sensor"] == "ahrs" and v.events[-1]["time_boot_s"] == 11.5
    assert not state.rejected


@pytest.mark.parametrize("payload, reason", [
    (b"\xff\xfe", "not UTF-8"),
    ("{not json", "not JSON"),
    ("[1, 2]", "not a JSON object"),
    ('{"schema": 2, "sysid": 1}', "schema 2 (expected 1)"),
    ('{"schema": 1}', "sysid missing or not 0-255"),
    ('{"schema": 1, "sysid": true}', "sysid missing or not 0-255"),
    ('{"schema": 1, "sysid": 999}', "sysid missing or not 0-255"),
    ('{"schema": 1, "sysid": 1, "sensors": [1]}', "health: bad field"),
    ('{"schema": 1, "sysid": 1, "sensors": {"gps": {"confidence": 1}}}', "health: bad field"),
])
def test_bad_payloads_are_counted_never_raised(payload, reason):
    state = FleetState()
    assert state.on_payload("health", payload, now_s=1.0) is False
    assert sum(state.rejected.values()) == 1
    assert any(k.startswith(reason) for k in state.rejected), state.rejected
    # what was computed before survives a bad payload
    good = FleetState()
    good.on_payload("health", json.dumps(payloads.health_json(3, health(), None, LINK)), 1.0)
    good.on_payload("health", payload, 2.0)
    assert good.vehicles[3].sensors["gps"].state == "ok"


def test_bad_attitude_and_event_fields_are_rejected():
    state = FleetState()
    assert not state.on_payload("attitude", '{"schema":1,"sysid":1,"roll_rad":"x","pitch_rad":0}', 1.0)
    assert not state.on_payload("events", '{"schema":1,"sysid":1,"state":"failed"}', 1.0)
    assert sum(state.rejected.values()) == 2
    assert state.vehicles[1].attitude_deg is None and not state.vehicles[1].events


def test_table_shows_states_staleness_and_offline():
    state = FleetState()
    state.on_payload("health", json.dumps(payloads.health_json(7, health(("ahrs",)), None, LINK)), 10.0)
    state.on_payload("health", json.dumps(payloads.health_json(9, health(), None, LINK)), 10.0)
    live = text_of(state, now=11.0)
    rows = {line.split("│")[1].strip(): line for line in live.splitlines() if line.count("│") > 5}
    assert "FAIL" in rows["7"] and "live" in rows["7"]
    assert "FAIL" not in rows["9"] and "ok" in rows["9"]
    stale = text_of(state, now=20.0)  # 10 s without health > 3 s
    assert "stale 10s" in stale
    state.on_alive(9, False)
    assert "offline" in text_of(state, now=11.0)
    state.on_payload("health", "garbage", 11.0)
    assert "rejected payloads: 1 (not JSON: 1)" in text_of(state, now=11.0)


def row_of(text, sysid):
    return next(line for line in text.splitlines()
                if line.count("│") > 5 and line.split("│")[1].strip() == str(sysid))


def test_attitude_is_current_only_while_live_with_the_link_up():
    """Issue 16 item 6: no attitude number survives a lost link, staleness or offline."""
    state = FleetState()
    state.on_payload("health", json.dumps(payloads.health_json(7, health(), None, LINK)), 10.0)
    state.on_payload("attitude", json.dumps(attitude(7)), 10.0)
    v = fleet_summary(state, 10.5, 3.0)["vehicles"]["7"]
    assert v["attitude"]["current"] and v["roll_deg"] == pytest.approx(11.459, abs=1e-3)
    assert v["attitude"]["sources"] == {"roll": "ahrs", "pitch": "ahrs", "heading": "ahrs"}
    assert "11.5" in row_of(text_of(state, 10.5), 7) and "ahrs" in row_of(text_of(state, 10.5), 7)
    # the service says the autopilot link is lost; health keeps coming, attitude stops
    state.on_payload("health", json.dumps(payloads.health_json(7, health(), None, LOST)), 11.0)
    for now in (11.0, 12.0):
        view = fleet_summary(state, now, 3.0)
        v = view["vehicles"]["7"]
        assert v["status"] == "live" and not v["attitude"]["current"]
        assert v["roll_deg"] is None and v["pitch_deg"] is None and v["heading_deg"] is None
        assert v["attitude"]["roll_deg"] == pytest.approx(11.459, abs=1e-3)  # kept, marked old
        assert needs_attention(view)
        row = row_of(text_of(state, now), 7)
        assert "LOST" in row and "11.5" not in row and "57.3" not in row and "ahrs" not in row
    # link back, attitude flowing again, then the attitude alone goes quiet
    state.on_payload("health", json.dumps(payloads.health_json(7, health(), None, LINK)), 12.0)
    state.on_payload("attitude", json.dumps(attitude(7, roll=0.3)), 12.0)
    assert fleet_summary(state, 12.1, 3.0)["vehicles"]["7"]["attitude"]["current"]
    state.on_payload("health", json.dumps(payloads.health_json(7, health(), None, LINK)), 15.5)
    assert not fleet_summary(state, 15.5, 3.0)["vehicles"]["7"]["attitude"]["current"]  # 3.5 s old
    state.on_alive(7, False)
    v = fleet_summary(state, 15.6, 3.0)["vehicles"]["7"]
    assert v["status"] == "offline" and v["roll_deg"] is None
    assert "17.2" not in row_of(text_of(state, 15.6), 7)


def test_sources_other_than_the_ahrs_are_shown_per_axis():
    state = FleetState()
    state.on_payload("health", json.dumps(payloads.health_json(7, health(("ahrs",)), None, LINK)), 1.0)
    state.on_payload("attitude", json.dumps(attitude(7, sources={
        "roll_source": "ekf", "pitch_source": "ekf", "heading_source": "heading_gps_wind"})), 1.0)
    assert "r:ekf p:ekf h:heading_gps_wind" in row_of(text_of(state, 1.5), 7)
    assert state.vehicles[7].trace[-1][1] == "virtual"  # not the autopilot's: traced apart


def test_worst_vehicle_first_and_absent_sensors_are_grey_not_bad():
    state = FleetState()
    sensors = {1: health(), 2: health(("gps",)), 3: health(), 4: health()}
    for sysid, h in sensors.items():
        state.on_payload("health", json.dumps(payloads.health_json(sysid, h, None,
                                                                  LOST if sysid == 3 else LINK)), 10.0)
    state.on_alive(4, False)
    absent = json.loads(json.dumps(payloads.health_json(1, health(), None, LINK)))
    absent["sensors"]["airspeed"] = {"state": "absent", "confidence": None, "reason": "no pitot fitted"}
    state.on_payload("health", json.dumps(absent), 10.0)
    assert worst_first(state, 10.5, 3.0) == [4, 3, 2, 1]  # offline, link lost, failed, ok
    assert fleet_summary(state, 10.5, 3.0)["order"] == ["4", "3", "2", "1"]
    assert state.vehicles[1].worst_state() == "ok"
    assert "abs" in row_of(text_of(state, 10.5), 1)


def test_trace_keeps_a_minute_and_hands_out_each_point_once():
    """The web page's trace: attitude points by source kind, EKF points from estimates,
    a minute kept, and a sequence cursor so a push neither repeats nor skips a point
    even when two arrive within the same millisecond."""
    state = FleetState()
    for i in range(700):  # 70 s at 10 Hz, attitude and estimates at the same instant
        t = 100.0 + 0.1 * i
        sources = SOURCES if i < 400 else {"roll_source": "ekf", "pitch_source": "ekf"}
        state.on_payload("attitude", json.dumps(attitude(5, roll=0.01 * i, sources=sources)), t)
        est = {"schema": 1, "sysid": 5, "values": {"ekf_roll": 0.01 * i, "ekf_pitch": None}}
        state.on_payload("estimates", json.dumps(est), t)  # no EKF pitch: no EKF point
        if i == 50:
            state.on_payload("estimates", json.dumps(dict(est, values={"ekf_roll": 0.0, "ekf_pitch": 0.0})), t)
    trace = state.vehicles[5].trace
    assert trace[-1][0] - trace[0][0] <= TRACE_S and trace[0][0] >= 169.9 - TRACE_S
    kinds = {k for _, k, *_ in trace}
    assert kinds == {"ahrs", "virtual"}  # the single EKF point (105 s) is older than a minute
    first = trace_points(state)["5"]
    assert [p[4] for p in first] == sorted({p[4] for p in first})  # seq strictly increasing
    cursor = {5: first[-1][4]}
    assert trace_points(state, cursor) == {}
    state.on_payload("attitude", json.dumps(attitude(5)), 170.0)
    state.on_payload("attitude", json.dumps(attitude(5)), 170.0)  # same instant, both kept
    assert [p[4] for p in trace_points(state, cursor)["5"]] == [cursor[5] + 1, cursor[5] + 2]
    assert state.on_payload("estimates", '{"schema": 1, "sysid": 5, "values": [1]}', 170.0) is False


class Publisher:
    """The service's real ZenohFeed on a loopback port, publishing built payloads."""

    def __init__(self, port, sysid=42, config_file=None):
        from companion.service.zenoh_feed import ZenohFeed, zenoh_config

        self.feed = ZenohFeed(zenoh_config(config_file, f"tcp/127.0.0.1:{port}"), "companion",
                              status=lambda: {"counters": {}})
        self.feed.bind(sysid)
        self.sysid = sysid
        self.failed = ()
        self.suspect = ()
        self.link = LINK
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self):
        self._thread.start()
        return self

    def _run(self):
        t = 0.0
        while not self._stop.is_set():
            self.feed.put("health", payloads.health_json(self.sysid, health(self.failed, self.suspect), None, self.link))
            if self.link["connected"]:  # the service publishes no attitude while the link is lost
                self.feed.put("attitude", attitude(self.sysid, t=t))
            t += 0.1
            self._stop.wait(0.1)

    def close(self):
        self._stop.set()
        self._thread.join(5)
        self.feed.close()


def wait_for(predicate, timeout=15.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return False


def test_real_zenoh_feed_reaches_the_dashboard_and_its_going_away_is_seen():
    from companion.dashboard.feed import FleetSubscriber, dashboard_config

    port = free_port(socket.SOCK_STREAM)
    pub = Publisher(port).start()
    sub = FleetSubscriber(dashboard_config(None, [f"tcp/127.0.0.1:{port}"]))
    try:
        # health and attitude come on separate subscriptions: wait for both
        assert wait_for(lambda: 42 in sub.state.vehicles and sub.state.vehicles[42].sensors
                        and sub.state.vehicles[42].attitude_deg is not None), "nothing arrived"
        with sub.lock:
            v = sub.state.vehicles[42]
            assert v.sensors["gps"].state == "ok" and v.alive is True
            assert v.attitude_deg[0] == pytest.approx(11.459, abs=1e-3)
        pub.close()
        assert wait_for(lambda: sub.state.vehicles[42].alive is False), "liveliness loss not seen"
        assert "offline" in text_of(sub.state, sub.clock())
    finally:
        sub.close()
        if not pub._stop.is_set():
            pub.close()


@pytest.mark.parametrize("failed, code", [((), 0), (("gps",), 1)])
def test_cli_once_json_and_exit_code(failed, code):
    port = free_port(socket.SOCK_STREAM)
    pub = Publisher(port)
    pub.failed = failed
    pub.start()
    try:
        out = subprocess.run([sys.executable, "-m", "companion.cli", "dashboard", "--once",
                              "--wait", "3", "--json", "--connect", f"tcp/127.0.0.1:{port}"],
                             capture_output=True, text=True, timeout=60, env=env())
    finally:
        pub.close()
    assert out.returncode == code, out.stderr
    view = json.loads(out.stdout)
    v = view["vehicles"]["42"]
    assert v["status"] == "live" and v["roll_deg"] == pytest.approx(11.459, abs=1e-3)
    assert v["sensors"]["gps"]["state"] == ("failed" if failed else "ok")


def test_cli_once_exits_1_while_the_autopilot_link_is_lost():
    """Issue 16 item 6: the service live, its autopilot link LOST for 11 s -> exit 1,
    and no attitude number in the table."""
    port = free_port(socket.SOCK_STREAM)
    pub = Publisher(port)
    pub.link = LOST
    pub.start()
    try:
        out = subprocess.run([sys.executable, "-m", "companion.cli", "dashboard", "--once",
                              "--wait", "3", "--connect", f"tcp/127.0.0.1:{port}"],
                             capture_output=True, text=True, timeout=60, env=env())
    finally:
        pub.close()
    assert out.returncode == 1, out.stdout + out.stderr
    row = row_of(out.stdout, 42)
    assert "live" in row and "LOST" in row and "11.5" not in row


def test_cli_once_with_nothing_to_see_says_so():
    port = free_port(socket.SOCK_STREAM)  # nobody listens there
    out = subprocess.run([sys.executable, "-m", "companion.cli", "dashboard", "--once", "--wait", "0.5",
                          "--connect", f"tcp/127.0.0.1:{port}"],
                         capture_output=True, text=True, timeout=60, env=env())
    assert out.returncode == 1
    assert "no vehicle seen yet" in out.stdout


def test_cli_bad_endpoint_is_a_clear_error():
    out = subprocess.run([sys.executable, "-m", "companion.cli", "dashboard", "--once",
                          "--connect", "bogus"], capture_output=True, text=True, timeout=60, env=env())
    assert out.returncode == 2
    assert "cannot open the Zenoh session" in out.stderr


# ---------------------------------------------------------------- fuzzing
from hypothesis import given, settings, strategies as st  # noqa: E402

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=True)
    | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=20)
# payloads that look like the service's (schema 1, a sysid) with arbitrary fields, so
# the field checks are reached, not only the header checks
shaped = st.fixed_dictionaries(
    {"schema": st.just(1), "sysid": st.integers(0, 255)},
    optional={"sensors": json_values, "link": json_values, "bitmask": json_values,
              "roll_rad": json_values, "pitch_rad": json_values, "heading_rad": json_values,
              "time_boot_s": json_values, "sensor": json_values, "state": json_values,
              "reason": json_values})


@settings(max_examples=300, deadline=None)
@given(topic=st.sampled_from(["health", "attitude", "events", "estimates", "other"]),
       payload=json_values | shaped | st.binary(max_size=64))
def test_any_payload_is_accepted_or_counted_and_the_table_still_renders(topic, payload):
    state = FleetState()
    raw = payload if isinstance(payload, bytes) else json.dumps(payload)
    ok = state.on_payload(topic, raw, now_s=1.0)
    assert ok or sum(state.rejected.values()) == 1
    text_of(state, now=2.0)  # rendering whatever was accepted never raises
