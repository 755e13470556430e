"""``companion replay LOG --realtime --speed X``: the log played out over MAVLink (and
Zenoh) as if live, to a pymavlink listener on loopback."""

from __future__ import annotations

import struct
import subprocess
import sys
import time

from real_data import ALFA_TLOG, require
from test_service_helpers import REPO, env, free_ports, write_config


def _excerpt(src, dst, start_s, length_s):
    """A valid .tlog holding [start, start+length) s of ``src`` (original frames)."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(src), dialect="ardupilotmega", robust_parsing=True)
    t0 = None
    with open(dst, "wb") as f:
        while True:
            msg = conn.recv_msg()
            if msg is None:
                break
            if msg.get_type() == "BAD_DATA":
                continue
            t0 = msg._timestamp if t0 is None else t0
            rel = msg._timestamp - t0
            if start_s <= rel < start_s + length_s:
                f.write(struct.pack(">Q", int(msg._timestamp * 1e6)) + bytes(msg.get_msgbuf()))
            elif rel >= start_s + length_s:
                break
    return dst


def test_realtime_replay_publishes_as_if_live(tmp_path):
    log = _excerpt(require(ALFA_TLOG), tmp_path / "excerpt.tlog", 20.0, 12.0)
    mav_port, zenoh_port = free_ports()
    config = write_config(tmp_path, zenoh_port)
    from mavlink_bridge import dialect

    mavutil = dialect.use()
    listener = mavutil.mavlink_connection(f"udpin:127.0.0.1:{mav_port}", dialect=dialect.NAME)
    cmd = [sys.executable, "-m", "companion.cli", "replay", str(log), "--out", str(tmp_path / "out"),
           "--realtime", "--speed", "4", "--config", str(config),
           "--mavlink-out", f"udpout:127.0.0.1:{mav_port}"]
    started = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=REPO, env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    msgs = []
    try:
        deadline = time.monotonic() + 40.0
        while time.monotonic() < deadline and proc.poll() is None:
            m = listener.recv_match(blocking=True, timeout=0.2)
            if m is not None and m.get_type() != "BAD_DATA":
                msgs.append((time.monotonic(), m))
        err = proc.communicate(timeout=10)[1].decode()
    finally:
        if proc.poll() is None:
            proc.kill()
        listener.close()
    assert proc.returncode == 0, err[-2000:]
    ours = [(t, m) for t, m in msgs if m.get_srcComponent() == 191]
    att = [(t, m) for t, m in ours if m.get_type() == "ATTITUDE"]
    assert len(att) >= 50 and any(m.get_type() == "HEARTBEAT" for _, m in ours)
    # paced: 12 s of log at 4x plays out over about 3 s, not as fast as possible
    span_wall = att[-1][0] - att[0][0]
    span_log = (att[-1][1].time_boot_ms - att[0][1].time_boot_ms) / 1000.0
    assert 2.0 <= span_log / span_wall <= 6.0, (span_log, span_wall)
    # the vehicle's own frames are forwarded (a GCS sees the vehicle), a GCS's are not
    assert any(m.get_srcComponent() == 1 and m.get_type() == "RAW_IMU" for _, m in msgs)
    assert not any(m.get_srcSystem() == 255 for _, m in msgs)
    assert time.monotonic() - started < 40.0
