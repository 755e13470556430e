"""The service's ``udpin`` receive path (``MavLink._recv_datagram``, issue 15): one
datagram, its frames in order, garbage counted, the sender answered as pymavlink's
``recv_match`` path does. Real MAVLink bytes over loopback UDP."""

from __future__ import annotations

import socket

from companion.testing.processes import free_ports
from mavlink_bridge import dialect
from mavlink_bridge.link import MavLink

mavlink = dialect.mavlink


def _frames(n, start=0):
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    return [bytes(mav.raw_imu_encode(1000 * (start + i), i, 0, -1000, 0, 0, 0, 0, 0, 0).pack(mav))
            for i in range(n)]


def test_every_frame_of_every_datagram_in_order_and_the_sender_answered():
    port = free_ports()[0]
    link = MavLink(f"udpin:127.0.0.1:{port}")
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    peer.settimeout(2.0)
    try:
        assert link._datagrams  # the lean path is the one under test
        three = _frames(3)
        peer.sendto(b"".join(three), ("127.0.0.1", port))  # three frames, one datagram
        peer.sendto(b"\x00\x11garbage" + _frames(1, start=3)[0], ("127.0.0.1", port))
        peer.sendto(_frames(1, start=4)[0], ("127.0.0.1", port))
        got = []
        for _ in range(20):
            msg = link.recv(0.5)
            if msg is None:
                break
            got.append(msg)
        imu = [m for m in got if m.get_type() == "RAW_IMU"]
        assert [m.time_usec for m in imu] == [0, 1000, 2000, 3000, 4000]
        assert link.counters["bad_data"] >= 1  # the garbage, counted, never raised
        assert link.recv(0.05) is None  # nothing left: a quiet link times out
        # the sender is a peer now: what we publish reaches it
        link.set_system_id(7)
        assert link.send_heartbeat(4)
        data, _ = peer.recvfrom(4096)
        out = mavlink.MAVLink(None).parse_buffer(data)
        assert out and out[0].get_type() == "HEARTBEAT" and out[0].get_srcSystem() == 7
    finally:
        peer.close()
        link.close()


def test_signed_links_keep_pymavlink_path():
    port = free_ports()[0]
    link = MavLink(f"udpin:127.0.0.1:{port}", signing_key=bytes(range(32)))
    try:
        assert not link._datagrams  # signing (and its link-id handling) stays with pymavlink
    finally:
        link.close()
