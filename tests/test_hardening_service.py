"""Hardening of the live service: it never dies on input (fuzzed MAVLink through the
engine, values beyond float32 on the way out), and only the configured ports are
open (checked in /proc for the service process)."""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path

from hypothesis import HealthCheck, given, settings, strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.config import load_config
from test_fuzz_frames import mavlink_messages, pack, parse_all
from test_service_helpers import free_port, free_ports, start_service, stop, wait_tcp, write_config


def _link():
    from mavlink_bridge.link import MavLink

    link = MavLink(f"udpout:127.0.0.1:{free_port()}")  # nobody listens: sends just go out
    link.set_system_id(1)
    return link


def test_send_value_beyond_float32_is_counted_not_raised():
    # Regression: struct.pack("<f", 1e39) raises OverflowError, which _send did not
    # catch; any estimate beyond float32 range would have killed the service.
    link = _link()
    assert link.send_named_float(1, "x", 1e39) is False
    assert link.send_attitude(1, 1e39, 0.0, 0.0, (0.0, 0.0, 0.0)) is False
    assert link.counters["send_errors"] == 2
    assert link.send_named_float(1, "x", 1.5) is True
    link.close()


def _autopilot_heartbeat():
    return parse_all(pack(mav2.MAVLink_heartbeat_message(1, 3, 81, 0, 4, 3)))[0]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(mavlink_messages(), st.integers(0, 3), st.floats(0.0, 0.5)),
                min_size=1, max_size=40))
def test_engine_never_raises_on_fuzzed_messages(items):
    from companion.service.engine import Engine

    config = load_config()
    link = _link()
    engine = Engine(config, link=link)
    logging.disable(logging.WARNING)
    try:
        now = 100.0
        engine.on_message(_autopilot_heartbeat(), now)
        for msg, source, dt in items:
            now += dt
            wire = parse_all(pack(msg, system_id=1 if source else 7, component_id=1 if source != 3 else 9))
            for m in wire:
                engine.on_message(m, now)
            engine.tick(now, backlog=False)
            engine.heartbeat(now)
        engine.tick(now + 10.0)  # past link_timeout_s: the link-lost path
        status = engine.status(now + 10.0)
        assert status["link"]["connected"] is False
    finally:
        logging.disable(logging.NOTSET)
        engine.close()
        link.close()


def _listening_sockets(pid: int):
    """(proto, local address, port) of every socket the process holds (Linux /proc)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    out = []
    for proto in ("tcp", "tcp6", "udp", "udp6"):
        for line in Path(f"/proc/net/{proto}").read_text().splitlines()[1:]:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            if inode not in inodes:
                continue
            if proto.startswith("tcp") and state != "0A":  # only LISTEN sockets are "open ports"
                continue
            addr_hex, port_hex = local.rsplit(":", 1)
            out.append((proto, addr_hex, int(port_hex, 16)))
    return out


def test_only_the_configured_ports_are_open(tmp_path):
    mav_port, zenoh_port = free_ports()
    config = write_config(tmp_path, zenoh_port)
    service = start_service(tmp_path, mav_port, config)
    try:
        assert wait_tcp(zenoh_port, 30.0), (tmp_path / "service.stderr").read_text()[-2000:]
        time.sleep(1.0)  # everything it opens at start-up is open by now
        sockets = _listening_sockets(service.pid)
    finally:
        stop(service)
    ports = {(proto.rstrip("6"), port) for proto, _, port in sockets}
    assert ("udp", mav_port) in ports and ("tcp", zenoh_port) in ports, sockets
    # UDP sockets without a fixed port (ephemeral, e.g. Zenoh's internal ones) would
    # show up here too: anything beyond the two configured ports is a finding.
    assert ports == {("udp", mav_port), ("tcp", zenoh_port)}, sockets
    loopback = {"0100007F", "00000000000000000000000001000000"}  # 127.0.0.1, ::1
    assert all(addr in loopback for _, addr, _ in sockets), f"bound beyond loopback: {sockets}"


def test_signing_required_accepts_only_correctly_signed_fresh_frames():
    """A signed link (signing_require) takes nothing but frames signed with its key:
    not unsigned MAVLink 2, not MAVLink 1 (which cannot be signed), not a wrong key,
    not a tampered frame, not a replayed one."""
    import random
    import socket

    from mavlink_bridge.link import MavLink

    key, wrong = bytes(range(32)), bytes(range(1, 33))
    port = free_port()
    link = MavLink(f"udpin:127.0.0.1:{port}", signing_key=key, signing_require=True)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = random.Random(11)

    def signed(k, ts, roll):
        sender = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
        sender.signing.secret_key, sender.signing.sign_outgoing = k, True
        sender.signing.link_id, sender.signing.timestamp = 0, ts
        return mav2.MAVLink_attitude_message(1000, roll, 0.0, 0.0, 0.0, 0.0, 0.0).pack(sender)

    now = link.mav.signing.timestamp  # 10 µs units since 2015: older stamps are refused
    good = [signed(key, now + 10 * i, 0.01 * i) for i in range(5)]
    bad = [pack(mav2.MAVLink_attitude_message(1000, 9.0, 0, 0, 0, 0, 0)),  # unsigned v2
           pack(mav2.MAVLink_attitude_message(1000, 9.0, 0, 0, 0, 0, 0), version=1),  # v1
           signed(wrong, now + 100, 9.0)]  # wrong key
    tampered = bytearray(signed(key, now + 200, 9.0))
    tampered[12] ^= 0x40  # a payload byte: the signature no longer matches
    bad.append(bytes(tampered))
    for _ in range(20):  # random signatures on a signed-looking frame
        frame = bytearray(signed(key, now + 300, 9.0))
        frame[-6:] = bytes(rng.randrange(256) for _ in range(6))
        bad.append(bytes(frame))
    for frame in good:
        sock.sendto(frame, ("127.0.0.1", port))
    for frame in bad + [good[0]]:  # ... and a replay of an accepted frame at the end
        sock.sendto(frame, ("127.0.0.1", port))
    accepted = []
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        msg = link.recv(0.1)
        if msg is not None and msg.get_type() == "ATTITUDE":
            accepted.append(round(msg.roll, 3))
    sock.close()
    link.close()
    assert accepted == [0.0, 0.01, 0.02, 0.03, 0.04], accepted


def test_status_queryable_survives_odd_queries():
    """Zenoh queries with odd parameters (garbage selectors, huge or binary payloads,
    wildcards, unicode) never break the status queryable: it answers a plain query
    afterwards, and trouble is counted in ``errors`` rather than raised."""
    import json as _json
    import socket

    import zenoh
    from companion.service.zenoh_feed import ZenohFeed, zenoh_config

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    feed = ZenohFeed(zenoh_config(None, f"tcp/127.0.0.1:{port}"), "companion",
                     lambda: {"schema": 1, "value": float("nan")})
    feed.bind(1)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", _json.dumps([f"tcp/127.0.0.1:{port}"]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    try:
        time.sleep(0.5)
        odd = ["companion/1/status?" + "&" * 50, "companion/1/status?x=" + "é" * 300,
               "companion/1/status?;;==;;", "companion/**", "companion/*/status?_time=[..]",
               "companion/1/status?" + "a=b&" * 500]
        for selector in odd:
            for payload in (None, b"\x00\xff" * 4096, "{not json"):
                try:
                    list(session.get(selector, payload=payload, timeout=1.0))
                except Exception:  # noqa: BLE001 - refusing a malformed selector client-side is fine
                    pass
        replies = [r for r in session.get("companion/1/status", timeout=2.0) if r.ok is not None]
    finally:
        session.close()
        feed.close()
    assert replies, "the queryable stopped answering after odd queries"
    body = _json.loads(replies[0].ok.payload.to_string())
    assert body == {"schema": 1, "value": None}  # NaN goes out as null, valid JSON
    assert feed.queries >= 2
