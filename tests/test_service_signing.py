"""MAVLink 2 signing on a real loopback link: frames signed with a wrong key are
rejected (the service never even sees an autopilot), the right key works, and our
own frames go out signed."""

from __future__ import annotations

from real_data import ALFA_TLOG, require
from test_service_helpers import (Client, free_ports, start_fake_autopilot, start_service, stop,
                                  wait_tcp, write_config)


def _key(path, hexkey):
    path.write_text(hexkey + "\n")
    path.chmod(0o600)
    return path


def test_signed_link_rejects_a_wrong_key(tmp_path):
    log = require(ALFA_TLOG)
    mav_port, zenoh_port = free_ports()
    good = _key(tmp_path / "good.key", "11" * 32)
    wrong = _key(tmp_path / "wrong.key", "22" * 32)
    config = write_config(tmp_path, zenoh_port,
                          f'signing_key_file = "{good}"\nsigning_require = true\n')
    service = start_service(tmp_path, mav_port, config)
    client = Client(mav_port, key=bytes.fromhex("11" * 32))
    try:
        assert wait_tcp(zenoh_port, 20.0), "service did not start"
        client.collect(0.5)
        bad = start_fake_autopilot(log, mav_port, tmp_path / "bad.json", "--start", "20",
                                   "--duration", "8", "--speed", "4", "--sign-key", str(wrong))
        bad.wait(timeout=20)
        during_bad = client.collect(0.5)
        ours_bad = [m for m in during_bad if m.get_srcComponent() == 191]
        assert ours_bad == [], "the service answered a wrongly signed autopilot"
        ok = start_fake_autopilot(log, mav_port, tmp_path / "ok.json", "--start", "20",
                                  "--duration", "10", "--speed", "4", "--sign-key", str(good))
        # wait for both: ATTITUDE can come before the next 1 Hz HEARTBEAT on a busy machine
        during_ok = client.collect(30.0, until=lambda ms: {"ATTITUDE", "HEARTBEAT"} <= {
            m.get_type() for m in ms if m.get_srcComponent() == 191})
        ok.kill()
        ok.wait(timeout=5)
    finally:
        code = stop(service)
        client.close()
    assert code == 0
    ours = [m for m in during_ok if m.get_srcComponent() == 191]
    assert any(m.get_type() == "HEARTBEAT" for m in ours)
    assert any(m.get_type() == "ATTITUDE" for m in ours)
    # our frames are signed with the shared key (the client checks signatures)
    assert client.conn.mav.signing.goodsig_count > 0
    assert all(m.get_signed() for m in ours)
    stderr = (tmp_path / "service.stderr").read_text()
    assert stderr.count("autopilot found") == 1
