"""The deployment layouts of README "Deploying", end to end with real peers on loopback:

* direct serial: the service on a pty serial pair (socat), the fake autopilot behind
  it, a GCS on ``--mavlink-out`` over UDP;
* MAVProxy as the router: the autopilot on MAVProxy's first master, the service on
  one of its outputs and publishing into a second master (``--mavlink-out``), a
  pymavlink GCS and a MAVSDK client on other outputs. MAVProxy sends every master's
  traffic to every output, so the companion's own frames come back to its input: a
  router loop, which must not mask the AHRS loss the fake autopilot plays.

Ports are ephemeral, timeouts generous (a loaded 2-core machine)."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from collections import Counter

import pytest

from real_data import ALFA_TLOG, require
from test_service_helpers import (REPO, env, free_port, start_fake_autopilot, stop,
                                  wait_udp_bound, write_config)

OURS = 191
AHRS_MESSAGES = ("ATTITUDE", "AHRS2", "ATTITUDE_QUATERNION")
LOSS_AT_S = 10.0  # log seconds after --start at which the autopilot's AHRS goes silent


def need_tool(name: str) -> str:
    """The tool's path; skip outside CI when it is missing, fail under CI."""
    path = shutil.which(name)
    if path is None:
        if os.environ.get("CI"):
            pytest.fail(f"{name} is not installed (.ci/run installs it)")
        pytest.skip(f"{name} is not installed on this machine")
    return path


def mavproxy_path() -> str:
    """mavproxy.py of this environment (a test dependency: the `test` extra)."""
    path = os.path.join(os.path.dirname(sys.executable), "mavproxy.py")
    assert os.path.exists(path), "MAVProxy is a test dependency: pip install -e '.[test]'"
    return path


def _drop_ahrs():
    return [a for m in AHRS_MESSAGES for a in ("--drop", f"{m}@{LOSS_AT_S}")]


class Gcs:
    """A pymavlink ground station listening on a UDP port, collecting in a thread."""

    def __init__(self, port: int):
        from mavlink_bridge import dialect

        mavutil = dialect.use()
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect=dialect.NAME)
        self.msgs = []  # (monotonic time, message)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            m = self.conn.recv_match(blocking=True, timeout=0.1)
            if m is not None and m.get_type() != "BAD_DATA":
                self.msgs.append((time.monotonic(), m))

    def ours(self, mtype):
        return [(t, m) for t, m in list(self.msgs)
                if m.get_srcComponent() == OURS and m.get_type() == mtype]

    def wait(self, predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate(self):
                return True
            time.sleep(0.2)
        return predicate(self)

    def close(self):
        self._stop.set()
        self._thread.join(timeout=2)
        self.conn.close()


def _service(tmp_path, mavlink_url, outs, *more, name="service"):
    """``companion run`` in its own process; stdout and stderr both go to the log file
    (as under systemd, where both are the journal)."""
    cmd = [sys.executable, "-m", "companion.cli", "--log-level", "INFO", "run",
           "--mavlink", mavlink_url, "--config", str(tmp_path / "companion.toml"), *more]
    for url in outs:
        cmd += ["--mavlink-out", url]
    out = open(tmp_path / f"{name}.stderr", "w")
    return subprocess.Popen(cmd, cwd=REPO, env=env(), stdout=out, stderr=subprocess.STDOUT)


def _texts(gcs):
    return [m.text for _, m in gcs.ours("STATUSTEXT")]


def _ahrs_failed(gcs):
    return any(t.startswith("AR ahrs failed") for t in _texts(gcs))


# -- direct serial + GCS over UDP ---------------------------------------------------------
def test_service_over_a_pty_serial_pair_with_a_gcs_over_udp(tmp_path):
    socat = need_tool("socat")
    log = require(ALFA_TLOG)
    pty, ap_port, gcs_port = tmp_path / "ttyAP", free_port(), free_port()
    write_config(tmp_path, free_port(socket.SOCK_STREAM), attitude_output="fallback")
    # the pty end is the service's "serial port"; the UDP end is the fake autopilot's
    bridge = subprocess.Popen([socat, f"PTY,link={pty},raw,echo=0",
                               f"UDP4-LISTEN:{ap_port},bind=127.0.0.1"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    gcs = Gcs(gcs_port)
    service = autopilot = None
    try:
        deadline = time.monotonic() + 20
        while not pty.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert pty.exists(), "socat made no pty"
        service = _service(tmp_path, f"{pty},921600", [f"udpout:127.0.0.1:{gcs_port}"])
        time.sleep(3.0)  # the service opened the port (it retries every 2 s if not)
        autopilot = start_fake_autopilot(log, ap_port, tmp_path / "ap.json", "--start", "20",
                                         "--duration", "25", "--speed", "2")
        ok = gcs.wait(lambda g: g.ours("HEARTBEAT") and g.ours("NAMED_VALUE_FLOAT")
                      and g.ours("COMPANION_SNAPSHOT"), 60.0)
        autopilot.wait(timeout=60)
    finally:
        code = stop(service) if service is not None else None
        for proc in (autopilot, bridge):
            if proc is not None and proc.poll() is None:
                proc.kill()
        gcs.close()
    err = (tmp_path / "service.stderr").read_text()
    assert ok, err[-3000:]
    assert code == 0, err[-3000:]
    assert {(m.get_srcSystem(), m.type, m.autopilot) for _, m in gcs.ours("HEARTBEAT")} == {(1, 18, 8)}
    # over the serial line: the stream requests reached the autopilot, and so did our frames
    report = json.loads((tmp_path / "ap.json").read_text())
    assert report["commands"].get("511", 0) >= 14, report
    assert report["from"].get("1/191", 0) > 0, report
    assert "autopilot found: system 1 component 1, ardupilot" in err


# -- MAVProxy as the router --------------------------------------------------------------
def _mavproxy(tmp_path, masters, outs):
    cmd = [sys.executable, mavproxy_path(), "--daemon", "--non-interactive",
           "--default-modules=", f"--state-basedir={tmp_path}"]
    cmd += [f"--master=udpin:127.0.0.1:{p}" for p in masters]
    cmd += [f"--out=udpout:127.0.0.1:{p}" for p in outs]
    return subprocess.Popen(cmd, cwd=tmp_path, stdin=subprocess.DEVNULL,
                            stdout=open(tmp_path / "mavproxy.out", "w"), stderr=subprocess.STDOUT)


class MavsdkClient:
    """A MAVSDK ground-station client: what ``Telemetry.attitude_euler`` reports."""

    def __init__(self, port: int):
        from mavsdk import ComponentType, Configuration, Mavsdk

        from mavlink_bridge.mavsdk_source import route_mavsdk_log

        route_mavsdk_log()
        self.mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        assert int(self.mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")) == 0
        self.updates = []  # (monotonic time, roll rad)
        self.telemetry = None

    def subscribe(self, timeout_s: float) -> bool:
        import math

        from mavsdk.plugins.telemetry import Telemetry

        system = self.mavsdk.first_autopilot(timeout_s)
        if system is None:
            return False
        self.telemetry = Telemetry(system)
        self.telemetry.subscribe_attitude_euler(
            lambda d, _ud=None: self.updates.append((time.monotonic(), math.radians(d.roll_deg))))
        return True

    def close(self):
        self.mavsdk.destroy()


@pytest.mark.parametrize("source", ["mavlink", "mavsdk"])
def test_mavproxy_router_gcs_sees_the_companion_and_a_loop_does_not_mask_an_ahrs_loss(
        tmp_path, source):
    log = require(ALFA_TLOG)
    ap_in, companion_in, service_port, gcs_port, sdk_port = (free_port() for _ in range(5))
    write_config(tmp_path, free_port(socket.SOCK_STREAM), attitude_output="fallback")
    outs = [service_port, gcs_port] + ([sdk_port] if source == "mavlink" else [])
    router = _mavproxy(tmp_path, [ap_in, companion_in], outs)
    gcs = Gcs(gcs_port)
    client = MavsdkClient(sdk_port) if source == "mavlink" else None
    if source == "mavlink":
        service = _service(tmp_path, f"udpin:127.0.0.1:{service_port}",
                           [f"udpout:127.0.0.1:{companion_in}"])
    else:
        service = _service(tmp_path, f"udpin://127.0.0.1:{service_port}",
                           [f"udpout:127.0.0.1:{companion_in}"], "--source", "mavsdk")
    autopilot = None
    try:
        assert wait_udp_bound(ap_in, 60.0) and wait_udp_bound(service_port, 60.0), \
            (tmp_path / "mavproxy.out").read_text()[-2000:]
        autopilot = start_fake_autopilot(log, ap_in, tmp_path / "ap.json", "--start", "20",
                                         "--duration", "40", "--speed", "2", *_drop_ahrs())
        if client is not None:
            assert client.subscribe(60.0), "the MAVSDK client saw no autopilot"
        ok = gcs.wait(lambda g: _ahrs_failed(g) and len(g.ours("ATTITUDE")) >= 20, 90.0)
        time.sleep(4.0)  # our ATTITUDE keeps looping back meanwhile
    finally:
        if autopilot is not None and autopilot.poll() is None:
            autopilot.kill()
        code = stop(service)
        stop(router)
        gcs.close()
        if client is not None:
            client.close()
    err = (tmp_path / "service.stderr").read_text()
    assert ok, (_texts(gcs), err[-3000:])
    assert code == 0, err[-3000:]
    # the GCS on another router output sees the companion: HEARTBEAT type 18, STATUSTEXT
    assert {m.type for _, m in gcs.ours("HEARTBEAT")} == {18}
    # the loop: our ATTITUDE came back to our input, yet the AHRS stayed failed
    ahrs_after = [t for t in _texts(gcs) if t.startswith("AR ahrs")]
    assert ahrs_after[-1].startswith("AR ahrs failed"), ahrs_after
    if source == "mavlink":
        counters = err[err.rindex("counters:"):]
        assert "'own_frames_ignored'" in counters, counters
    else:
        assert "ignored: {'ATTITUDE from 1/191'" in err, err[-3000:]
    # ATTITUDE policy ("fallback"): none of ours while the autopilot's AHRS was healthy
    vehicle_att = [t for t, m in gcs.msgs if m.get_type() == "ATTITUDE" and m.get_srcComponent() == 1]
    ours_att = gcs.ours("ATTITUDE")
    assert vehicle_att and ours_att[0][0] > vehicle_att[-1]
    if client is not None:
        _check_mavsdk_client(client, vehicle_att, ours_att)


def _check_mavsdk_client(client, vehicle_att, ours_att):
    """MAVSDK merges every component's ATTITUDE into Telemetry.attitude_euler: with the
    fallback policy its updates are the autopilot's while healthy and ours after."""
    before = [u for u in client.updates if u[0] <= vehicle_att[-1] + 0.05]
    after = [u for u in client.updates if u[0] > ours_att[0][0]]
    assert before, "MAVSDK reported no attitude while the autopilot's AHRS was healthy"
    assert len(after) >= 10, "MAVSDK reported no attitude after the autopilot's AHRS loss"
    our_rolls = [m.roll for _, m in ours_att]
    matched = sum(any(abs(r - x) < 1e-4 for x in our_rolls) for _, r in after)
    assert matched >= 0.9 * len(after), (matched, len(after))


# -- MAVSDK source: stream requests reach the autopilot ----------------------------------
@pytest.mark.parametrize("refuse", [False, True])
def test_mavsdk_source_sends_the_same_stream_requests(tmp_path, refuse):
    """Same SET_MESSAGE_INTERVAL set and rates as the pymavlink path; refused on
    ArduPilot: the REQUEST_DATA_STREAM fallback too. Answers are logged."""
    log = require(ALFA_TLOG)
    in_port, gcs_port = free_port(), free_port()
    write_config(tmp_path, free_port(socket.SOCK_STREAM), attitude_output="fallback")
    service = _service(tmp_path, f"udpin://127.0.0.1:{in_port}", [f"udpout:127.0.0.1:{gcs_port}"],
                       "--source", "mavsdk")
    gcs = Gcs(gcs_port)
    autopilot = None
    try:
        assert wait_udp_bound(in_port, 60.0), "MAVSDK never bound its UDP port"
        autopilot = start_fake_autopilot(log, in_port, tmp_path / "ap.json", "--start", "20",
                                         "--duration", "20", "--speed", "2",
                                         *(["--refuse-intervals"] if refuse else []))
        autopilot.wait(timeout=60)
    finally:
        if autopilot is not None and autopilot.poll() is None:
            autopilot.kill()
        code = stop(service)
        gcs.close()
    err = (tmp_path / "service.stderr").read_text()
    assert code == 0, err[-3000:]
    from mavlink_bridge.link import MAV_AUTOPILOT_ARDUPILOTMEGA, stream_requests

    expected = Counter(mid for _, mid, _ in stream_requests(MAV_AUTOPILOT_ARDUPILOTMEGA, 50.0, 10.0))
    report = json.loads((tmp_path / "ap.json").read_text())
    n = sum(expected.values())
    assert report["commands"].get("511", 0) >= n, report["commands"]
    answer = f"0 accepted, {n} refused" if refuse else f"{n} accepted, 0 refused"
    assert f"SET_MESSAGE_INTERVAL (MAVSDK): {answer}" in err, err[-3000:]
    assert (report["received"].get("REQUEST_DATA_STREAM", 0) >= 6) is refuse, report["received"]
    # MAVSDK's own lines go through Python logging: in the journal, without colour codes
    assert "INFO mavsdk: MAVSDK version" in err and "\x1b[" not in err
