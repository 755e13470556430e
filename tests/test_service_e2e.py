"""End to end on loopback: a fake autopilot process streams the real ALFA tlog over
UDP (original frame bytes) to ``companion run`` in its own process; a pymavlink client
and a Zenoh watcher (another process) check what comes out."""

from __future__ import annotations

import json
import math
import socket
import threading
import time

import pytest

from real_data import ALFA_TLOG, require
from test_service_helpers import (Client, free_ports, start_fake_autopilot, start_service,
                                  start_zenoh_watch, stop, wait_tcp, write_config)

OUR_COMP = 191
GPS_BIT = 1 << 4  # SENSORS order: imu, accel, gyro, mag, gps, ...
FAILED_MASK = "hlth_fail"  # the health monitor's health_failed_mask channel, as NAMED_VALUE_INT


def _ours(msgs, mtype):
    return [m for m in msgs if m.get_type() == mtype and m.get_srcComponent() == OUR_COMP]


def _complete(msgs) -> bool:
    texts = [m.text for m in _ours(msgs, "STATUSTEXT")]
    return (all(_ours(msgs, t) for t in ("HEARTBEAT", "ATTITUDE", "ATTITUDE_QUATERNION",
                                         "NAMED_VALUE_FLOAT", "NAMED_VALUE_INT", "COMPANION_SNAPSHOT"))
            and any("gps" in t and "failed" in t for t in texts)
            and any(m.value & GPS_BIT for m in _ours(msgs, "NAMED_VALUE_INT") if m.name == FAILED_MASK))


def test_live_service_end_to_end(tmp_path):
    log = require(ALFA_TLOG)
    mav_port, zenoh_port = free_ports()
    config = write_config(tmp_path, zenoh_port)
    # a stand-in for systemd's notify socket: READY / WATCHDOG / STOPPING land here
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(tmp_path / "notify.sock"))
    notify.settimeout(0.2)
    notes = []
    done = threading.Event()

    def drain():
        while not done.is_set():
            try:
                notes.append(notify.recv(4096).decode())
            except socket.timeout:
                pass

    drainer = threading.Thread(target=drain, daemon=True)
    drainer.start()
    service = start_service(tmp_path, mav_port, config, extra_env={
        "NOTIFY_SOCKET": str(tmp_path / "notify.sock"), "WATCHDOG_USEC": "1000000"})
    watcher = client = autopilot = None
    try:
        assert wait_tcp(zenoh_port, 15.0), "service never opened its Zenoh listener"
        watcher = start_zenoh_watch(zenoh_port, tmp_path / "zenoh.json")
        client = Client(mav_port)
        client.collect(0.5)  # registered with the service before any output
        # 30 s of flight from t=20 s at 4x; GPS stops 8 s in: a real input failure.
        autopilot = start_fake_autopilot(log, mav_port, tmp_path / "autopilot.json",
                                         "--start", "20", "--duration", "30", "--speed", "4",
                                         "--drop", "GPS_RAW_INT@8", "--drop", "GLOBAL_POSITION_INT@8")
        msgs = client.collect(25.0, until=_complete)
        autopilot.terminate()  # enough seen; it still writes its report
        autopilot.wait(timeout=10)
    finally:
        code = stop(service)
        if client is not None:
            client.close()
        if autopilot is not None and autopilot.poll() is None:
            autopilot.kill()
    assert code == 0, (tmp_path / "service.stderr").read_text()[-3000:]
    time.sleep(0.3)
    done.set()
    drainer.join(timeout=2)
    notify.close()
    assert "READY=1" in notes and notes[-1] == "STOPPING=1", notes[:5]
    assert notes.count("WATCHDOG=1") >= 5  # every 0.5 s for the whole run
    assert any(n.startswith("STATUS=autopilot 1") for n in notes)
    stderr = (tmp_path / "service.stderr").read_text()
    assert "autopilot found: system 1 component 1, ardupilot" in stderr

    # -- MAVLink --------------------------------------------------------------
    hb = _ours(msgs, "HEARTBEAT")
    assert hb, "no HEARTBEAT from component 191"
    assert {(m.get_srcSystem(), m.type, m.autopilot) for m in hb} == {(1, 18, 8)}
    assert {m.system_status for m in hb} <= {1, 3, 4, 5}
    att = _ours(msgs, "ATTITUDE")
    assert len(att) >= 20
    assert all(abs(m.roll) <= math.pi and abs(m.pitch) <= math.pi / 2 for m in att)
    # One ATTITUDE per output epoch: the log's IMU is 10.0 Hz (jittered 40-160 ms), so
    # about 10 Hz in autopilot time; 9 Hz leaves room for epochs the frontend leaves
    # without roll/pitch. (At 200 Hz IMU it is 50 Hz: benchmarks/bench_service_latency.py.)
    times = sorted({m.time_boot_ms for m in att})
    span_s = (times[-1] - times[0]) / 1000.0
    assert len(times) / span_s >= 9.0, f"{len(times)} ATTITUDE in {span_s:.1f} s of autopilot time"
    quat = _ours(msgs, "ATTITUDE_QUATERNION")
    assert quat and all(abs(math.sqrt(q.q1**2 + q.q2**2 + q.q3**2 + q.q4**2) - 1) < 1e-4 for q in quat)
    names = {m.name for m in _ours(msgs, "NAMED_VALUE_FLOAT")}
    assert {"v_roll", "v_pitch"} <= names and all(len(n) <= 10 for n in names)
    assert {m.name for m in _ours(msgs, "NAMED_VALUE_INT")} >= {FAILED_MASK}
    texts = [m.text for m in _ours(msgs, "STATUSTEXT")]
    assert any("gps" in t and "failed" in t for t in texts), texts
    assert any(m.value & GPS_BIT for m in _ours(msgs, "NAMED_VALUE_INT") if m.name == FAILED_MASK)

    # the project dialect's message: decoded, consistent with the channel list and ATTITUDE
    from companion.config import load_config
    from companion.pipeline import build_core
    from companion.service.payloads import layout_crc

    snaps = _ours(msgs, "COMPANION_SNAPSHOT")
    assert snaps
    registry = list(build_core(load_config(config)).registry)
    assert {s.layout_crc for s in snaps} == {layout_crc(registry)}
    roll_index = [c.name for c in registry].index("roll")
    by_time = {m.time_boot_ms: m.roll for m in att}
    matched = [(s.values[roll_index - s.first_channel], by_time[s.time_boot_ms]) for s in snaps
               if s.time_boot_ms in by_time and s.first_channel <= roll_index < s.first_channel + s.count]
    assert matched and all(abs(a - b) < 1e-6 for a, b in matched)

    # never anything that commands the vehicle: only SET_MESSAGE_INTERVAL requests
    report = json.loads((tmp_path / "autopilot.json").read_text())
    assert set(report["commands"]) == {"511"}, report["commands"]
    assert set(report["received"]) <= {"HEARTBEAT", "ATTITUDE", "ATTITUDE_QUATERNION",
                                       "NAMED_VALUE_FLOAT", "NAMED_VALUE_INT", "STATUSTEXT",
                                       "COMPANION_SNAPSHOT", "COMMAND_LONG", "REQUEST_DATA_STREAM"}

    # -- Zenoh (the watcher exits when the liveliness token goes) ----------------
    try:
        watcher.wait(timeout=20)
    except Exception:
        watcher.kill()
        pytest.fail("Zenoh watcher did not see the liveliness token disappear")
    z = json.loads((tmp_path / "zenoh.json").read_text())
    assert z["counts"].get("health", 0) >= 1 and z["counts"].get("attitude", 0) >= 5, z["counts"]
    first_att = z["first"]["attitude"]
    assert first_att["schema"] == 1 and first_att["sysid"] == 1
    assert -math.pi <= first_att["roll_rad"] <= math.pi
    assert set(z["last"]["health"]["sensors"]) >= {"imu", "gps", "ahrs"}
    assert z["counts"].get("events", 0) >= 1
    status = z["status"]
    assert status["schema"] == 1 and status["sysid"] == 1
    assert status["config"]["service"]["component_id"] == 191
    assert [c["name"] for c in status["channels"]] == [c.name for c in registry]
    assert status["snapshot"] is not None and "roll" in status["snapshot"]["values"]
    kinds = [a["kind"] for a in z["alive"] if a["key"] == "companion/1/alive"]
    assert kinds[:1] == ["put"] and kinds[-1] == "delete" and z["gone"]
