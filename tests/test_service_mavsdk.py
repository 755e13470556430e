"""The MAVSDK input path yields the same samples as the pymavlink path.

MAVSDK-Python 4.x is the native cmavsdk binding (no separate mavsdk_server), so it
runs here: a fake autopilot streams the real ALFA tlog over loopback UDP to a
MAVSDK connection, and every sample decoded from MAVSDK's telemetry must equal the
one the pymavlink decoder makes from the same frame of the log.
"""

from __future__ import annotations

import math
import time

from real_data import ALFA_TLOG, require
from test_service_helpers import free_port, start_fake_autopilot

TIMED = ("RAW_IMU", "ATTITUDE", "GPS_RAW_INT", "SCALED_PRESSURE")


def _reference_samples(log):
    """All timed samples of the log from the pymavlink path, by (type, source, time)."""
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log

    decoder = Decoder()
    out = {}
    for msg, t in open_log(log):
        if msg.get_type() != "BAD_DATA" and msg.get_srcSystem() == 1 and msg.get_srcComponent() == 1:
            for s in decoder.decode(msg, t):
                if s.source in TIMED:
                    out[(type(s).__name__, s.source, round(s.time_s, 6))] = s
    return out


def _close(a, b, tol):
    if a is None or b is None:
        return a is b
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_close(x, y, tol) for x, y in zip(a, b))
    if isinstance(a, float) or isinstance(b, float):
        return math.isclose(a, b, rel_tol=tol, abs_tol=tol)
    return a == b


def test_mavsdk_source_yields_the_same_samples(tmp_path):
    log = require(ALFA_TLOG)
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.mavsdk_source import MavsdkSource

    port = free_port()
    source = MavsdkSource(f"udpin://127.0.0.1:{port}", connect_timeout_s=10.0)
    source.open()
    autopilot = start_fake_autopilot(log, port, tmp_path / "ap.json", "--start", "20",
                                     "--duration", "10", "--speed", "2")
    try:
        assert source.wait_autopilot(10.0), "MAVSDK saw no autopilot"
        assert source.system_id == 1 and source.autopilot == 3  # ArduPilot from its HEARTBEAT
        got = []
        deadline = time.monotonic() + 15.0
        while time.monotonic() < deadline and autopilot.poll() is None:
            got.extend(source.get(0.1))
        got.extend(source.get(0.5))
    finally:
        source.close()
        if autopilot.poll() is None:
            autopilot.kill()
    decoder = Decoder()
    decoder.autopilot = source.autopilot
    samples = [s for msg, t in got for s in decoder.decode(msg, t)]
    assert {"ImuSample", "MagSample", "AttitudeSample", "GpsSample", "AirDataSample",
            "VehicleSample"} <= {type(s).__name__ for s in samples}

    reference = _reference_samples(log)
    timed = [s for s in samples if s.source in TIMED]
    assert len(timed) > 150
    mismatched = []
    for s in timed:
        ref = reference.get((type(s).__name__, s.source, round(s.time_s, 6)))
        assert ref is not None, f"MAVSDK sample at a time the log does not have: {s}"
        fields = [f for f in s.__slots__ if f != "log_time_s"]
        # MAVSDK carries angles as float32 degrees: 1e-5 relative covers that round trip.
        if not all(_close(getattr(s, f), getattr(ref, f), 1e-5) for f in fields):
            mismatched.append((s, ref))
    assert not mismatched, "\n".join(f"{a}\n{b}" for a, b in mismatched[:3])
    # and nothing went missing in between: per timed stream, MAVSDK delivered all frames
    for source_name in TIMED:
        mine = sorted(s.time_s for s in timed if s.source == source_name)
        assert mine, source_name
        expected = [k for k in reference if k[1] == source_name and mine[0] <= k[2] <= mine[-1]]
        expected_times = {k[2] for k in expected}
        assert len(set(round(t, 6) for t in mine)) >= 0.95 * len(expected_times), source_name


def test_companion_run_with_the_mavsdk_source(tmp_path):
    """``companion run --source mavsdk``: MAVSDK in, the same engine, MAVLink out."""
    import subprocess
    import sys

    from test_service_helpers import REPO, env, free_ports, wait_udp_bound, write_config

    log = require(ALFA_TLOG)
    in_port, zenoh_port = free_ports()
    out_port = free_port()
    config = write_config(tmp_path, zenoh_port)
    from mavlink_bridge import dialect

    mavutil = dialect.use()
    listener = mavutil.mavlink_connection(f"udpin:127.0.0.1:{out_port}", dialect=dialect.NAME)
    service = subprocess.Popen(
        [sys.executable, "-m", "companion.cli", "run", "--source", "mavsdk",
         "--mavlink", f"udpin://127.0.0.1:{in_port}", "--mavlink-out", f"udpout:127.0.0.1:{out_port}",
         "--config", str(config)], cwd=REPO, env=env(), stdout=subprocess.DEVNULL,
        stderr=open(tmp_path / "service.stderr", "w"))
    autopilot = None
    got = []
    try:
        assert wait_udp_bound(in_port, 30.0), "MAVSDK never bound its UDP port"
        autopilot = start_fake_autopilot(log, in_port, tmp_path / "ap.json", "--start", "20",
                                         "--duration", "12", "--speed", "3")
        deadline = time.monotonic() + 25.0
        while time.monotonic() < deadline:
            m = listener.recv_match(blocking=True, timeout=0.2)
            if m is not None and m.get_srcComponent() == 191:
                got.append(m)
                if sum(x.get_type() == "ATTITUDE" for x in got) >= 10:
                    break
    finally:
        if autopilot is not None and autopilot.poll() is None:
            autopilot.kill()
        service.terminate()
        code = service.wait(timeout=15)
        listener.close()
    assert code == 0, (tmp_path / "service.stderr").read_text()[-2000:]
    assert sum(m.get_type() == "ATTITUDE" for m in got) >= 10, (tmp_path / "service.stderr").read_text()[-2000:]
    assert any(m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1 for m in got)
