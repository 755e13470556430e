"""Link loss and autopilot reboot: the service keeps running, says STANDBY while its
inputs are stale, and resumes (re-requesting streams) when data returns — here from
an autopilot whose clock restarted (a second fake autopilot playing an earlier part
of the log, so time_boot goes back by ~15 s)."""

from __future__ import annotations

import json

from real_data import ALFA_TLOG, require
from test_service_helpers import (Client, free_ports, start_fake_autopilot, start_service, stop,
                                  wait_tcp, write_config)

MAV_STATE_STANDBY = 3


def _ours(msgs, mtype):
    return [m for m in msgs if m.get_type() == mtype and m.get_srcComponent() == 191]


def test_link_loss_and_reboot_are_survived(tmp_path):
    log = require(ALFA_TLOG)
    mav_port, zenoh_port = free_ports()
    config = write_config(tmp_path, zenoh_port, "link_timeout_s = 1.0\n")
    service = start_service(tmp_path, mav_port, config)
    client = Client(mav_port)
    try:
        assert wait_tcp(zenoh_port, 20.0), "service did not start"
        client.collect(0.5)
        first = start_fake_autopilot(log, mav_port, tmp_path / "first.json", "--start", "20",
                                     "--duration", "6", "--speed", "3")
        before = client.collect(20.0, until=lambda ms: bool(_ours(ms, "ATTITUDE")))
        first.wait(timeout=20)
        # silence: wait for a STANDBY heartbeat (inputs stale)
        gap = client.collect(8.0, until=lambda ms: any(
            m.system_status == MAV_STATE_STANDBY for m in _ours(ms, "HEARTBEAT")))
        gap += client.collect(1.5)  # still silent: nothing but heartbeats may come
        rebooted = start_fake_autopilot(log, mav_port, tmp_path / "rebooted.json", "--start", "5",
                                        "--duration", "6", "--speed", "3")
        after = client.collect(20.0, until=lambda ms: len(_ours(ms, "ATTITUDE")) >= 5 and any(
            m.system_status != MAV_STATE_STANDBY for m in _ours(ms, "HEARTBEAT")))
        rebooted.wait(timeout=20)
    finally:
        code = stop(service)
        client.close()
    assert code == 0
    assert _ours(before, "ATTITUDE"), "no output before the link loss"
    standby = [i for i, m in enumerate(gap) if m.get_type() == "HEARTBEAT"
               and m.get_srcComponent() == 191 and m.system_status == MAV_STATE_STANDBY]
    assert standby, "no STANDBY heartbeat while the autopilot was silent"
    stale = {m.get_type() for m in gap[standby[0]:] if m.get_srcComponent() == 191}
    assert stale == {"HEARTBEAT"}, f"published while inputs were stale: {stale}"
    assert len(_ours(after, "ATTITUDE")) >= 5, "no output after the autopilot came back"
    assert any(m.system_status != MAV_STATE_STANDBY for m in _ours(after, "HEARTBEAT"))
    stderr = (tmp_path / "service.stderr").read_text()
    assert "inputs stale" in stderr and "link back" in stderr
    assert "clock restarted" in stderr
    # the streams were requested again from the rebooted autopilot
    assert json.loads((tmp_path / "rebooted.json").read_text())["commands"].get("511", 0) > 0
