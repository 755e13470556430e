"""A sensor that failed before a link dropout is still failed after it (live service).

The fake autopilot plays the real ALFA log with its GPS stopped mid-flight, then goes
silent (a link dropout); when it comes back the service restarts its pipeline. The
restarted health monitor must not call the GPS ``absent`` (a vehicle without one): it
had reported and failed, so it stays failed in ``health_failed_mask`` (and the log says
no "gps -> absent")."""

from __future__ import annotations

from real_data import ALFA_TLOG, require
from test_service_helpers import (Client, free_ports, start_fake_autopilot, start_service, stop,
                                  wait_tcp, write_config)

OUR_COMP = 191
GPS_BIT = 1 << 4  # SENSORS order: imu, accel, gyro, mag, gps, ...
MAV_STATE_STANDBY = 3


def _ours(msgs, mtype):
    return [m for m in msgs if m.get_type() == mtype and m.get_srcComponent() == OUR_COMP]


def test_a_gps_failed_before_a_link_dropout_stays_failed_after_it(tmp_path):
    log = require(ALFA_TLOG)
    mav_port, zenoh_port = free_ports()
    config = write_config(tmp_path, zenoh_port, "link_timeout_s = 1.0\n")
    service = start_service(tmp_path, mav_port, config)
    client = Client(mav_port)
    autopilot = None
    try:
        assert wait_tcp(zenoh_port, 20.0), "service did not start"
        client.collect(0.5)
        # log seconds 20..70 at 4x: GPS stops 8 s in, silence from 25 s to 35 s (2.5 s
        # of wall time > link_timeout_s), then 35 s more of data (> absent_after_s)
        autopilot = start_fake_autopilot(log, mav_port, tmp_path / "autopilot.json",
                                         "--start", "20", "--duration", "50", "--speed", "4",
                                         "--drop", "GPS_RAW_INT@8", "--drop", "GLOBAL_POSITION_INT@8",
                                         "--pause", "25:35")
        msgs = client.collect(40.0, until=lambda _ms: autopilot.poll() is not None)
        msgs += client.collect(1.0)
    finally:
        code = stop(service)
        client.close()
        if autopilot is not None and autopilot.poll() is None:
            autopilot.kill()
    stderr = (tmp_path / "service.stderr").read_text()
    assert code == 0, stderr[-3000:]
    assert "link back" in stderr, "no link dropout seen by the service"
    beats = _ours(msgs, "HEARTBEAT")
    standby = [i for i, m in enumerate(msgs) if m in beats and m.system_status == MAV_STATE_STANDBY]
    assert standby, "no STANDBY heartbeat during the dropout"
    masks = [(i, m.value) for i, m in enumerate(msgs)
             if m.get_type() == "NAMED_VALUE_INT" and m.get_srcComponent() == OUR_COMP
             and m.name == "hlth_fail"]
    # the dropout: from the first STANDBY heartbeat to the next other one (the log's
    # end is a link loss too: its STANDBY heartbeats close the "after" part)
    back = next(i for i, m in enumerate(msgs) if i > standby[0] and m in beats
                and m.system_status != MAV_STATE_STANDBY)
    end = next((i for i in standby if i > back), len(msgs))
    before = [v for i, v in masks if i < standby[0]]
    after = [v for i, v in masks if back < i < end]
    assert any(v & GPS_BIT for v in before), "GPS never failed before the dropout"
    assert len(after) >= 10, f"only {len(after)} health masks after the dropout"
    # every mask after the restart: GPS still failed (without the carry-over it was
    # unknown, then absent: bit 0)
    assert all(v & GPS_BIT for v in after), after
    restart = stderr.index("link back")
    assert "health: gps -> absent" not in stderr[restart:], stderr[restart:restart + 3000]
