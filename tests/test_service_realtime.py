"""``companion replay LOG --realtime --speed X``: the log played out over MAVLink (and
Zenoh) as if live, to pymavlink listeners on loopback (no ``--out``: nothing is written)."""

from __future__ import annotations

import subprocess
import sys
import time

from real_data import ALFA_TLOG, require
from test_service_helpers import env, free_port, free_ports, write_config

from companion.testing.tlog import tlog_excerpt as _excerpt


def _play(tmp_path, log, *more):
    """Run the real-time replay to two listeners; ([(time, msg)] of each, stderr)."""
    from mavlink_bridge import dialect

    mavutil = dialect.use()
    ports = [free_port(), free_port()]
    config = write_config(tmp_path, free_ports()[1], attitude_output="fallback")
    listeners = [mavutil.mavlink_connection(f"udpin:127.0.0.1:{p}", dialect=dialect.NAME)
                 for p in ports]
    cmd = [sys.executable, "-m", "companion.cli", "replay", str(log), "--realtime", "--speed", "4",
           "--config", str(config), *more]
    for p in ports:
        cmd += ["--mavlink-out", f"udpout:127.0.0.1:{p}"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    got = [[], []]
    try:
        deadline = time.monotonic() + 40.0
        while time.monotonic() < deadline and proc.poll() is None:
            for i, listener in enumerate(listeners):
                m = listener.recv_match(blocking=True, timeout=0.05)
                while m is not None:
                    if m.get_type() != "BAD_DATA":
                        got[i].append((time.monotonic(), m))
                    m = listener.recv_match(blocking=False)
        err = proc.communicate(timeout=10)[1].decode()
    finally:
        if proc.poll() is None:
            proc.kill()
        for listener in listeners:
            listener.close()
    assert proc.returncode == 0, err[-2000:]
    assert list(tmp_path.iterdir()) == [tmp_path / "companion.toml"]  # no --out: no files
    return got, err


def test_realtime_replay_publishes_as_if_live(tmp_path):
    log = _excerpt(require(ALFA_TLOG), tmp_path.parent / f"{tmp_path.name}.tlog", 20.0, 12.0)
    started = time.monotonic()
    (msgs, second), _ = _play(tmp_path, log)
    assert len(second) >= 0.9 * len(msgs)  # every --mavlink-out gets the stream
    ours = [(t, m) for t, m in msgs if m.get_srcComponent() == 191]
    snaps = [(t, m) for t, m in ours if m.get_type() == "COMPANION_SNAPSHOT"]
    assert len(snaps) >= 30 and any(m.get_type() == "HEARTBEAT" for _, m in ours)
    # the log's AHRS is healthy throughout: no ATTITUDE of ours ([service] attitude_output)
    assert not any(m.get_type() == "ATTITUDE" for _, m in ours)
    # paced: 12 s of log at 4x plays out over about 3 s, not as fast as possible
    span_wall = snaps[-1][0] - snaps[0][0]
    span_log = (snaps[-1][1].time_boot_ms - snaps[0][1].time_boot_ms) / 1000.0
    assert 2.0 <= span_log / span_wall <= 6.0, (span_log, span_wall)
    # the vehicle's own frames are forwarded (a GCS sees the vehicle), a GCS's are not
    assert any(m.get_srcComponent() == 1 and m.get_type() == "RAW_IMU" for _, m in msgs)
    assert not any(m.get_srcSystem() == 255 for _, m in msgs)
    assert time.monotonic() - started < 40.0
    # a log cannot answer stream requests: none are sent
    assert not any(m.get_type() in ("COMMAND_LONG", "REQUEST_DATA_STREAM") for _, m in ours)


def test_injected_ahrs_loss_also_silences_the_forwarded_vehicle_attitude(tmp_path):
    """``--inject ahrs:loss@4``: the GCS must see the loss, so the vehicle's ATTITUDE
    (and AHRS2, AHRS3) stop being forwarded; the companion's ATTITUDE takes over."""
    log = _excerpt(require(ALFA_TLOG), tmp_path.parent / f"{tmp_path.name}.tlog", 20.0, 14.0)
    (msgs, _), err = _play(tmp_path, log, "--inject", "ahrs:loss@4")
    vehicle = [(t, m) for t, m in msgs if m.get_srcComponent() == 1]
    raw, att = [], []  # autopilot ms of each RAW_IMU; of the last RAW_IMU before each attitude
    for _, m in vehicle:
        if m.get_type() == "RAW_IMU":
            raw.append(m.time_usec / 1000)
        elif m.get_type() in ("ATTITUDE", "ATTITUDE_QUATERNION", "AHRS2", "AHRS3") and raw:
            att.append(raw[-1])  # AHRS2 has no time field of its own
    assert att and raw
    # the log's first IMU sample is the injection's time origin
    assert max(att) < raw[0] + 4500, (raw[0], max(att))
    assert raw[-1] > raw[0] + 10000  # while the rest of the vehicle's frames still flow
    ours = [m for _, m in msgs if m.get_srcComponent() == 191 and m.get_type() == "ATTITUDE"]
    assert ours and min(m.time_boot_ms for m in ours) >= raw[0] + 4000
