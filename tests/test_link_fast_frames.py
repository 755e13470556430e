"""The service's most frequent frames (ATTITUDE, ATTITUDE_QUATERNION, NAMED_VALUE_*)
are packed without pymavlink's message objects (``MavLink._send_fields``, issue 15):
byte for byte the frames pymavlink builds, over real loopback UDP."""

from __future__ import annotations

import math
import socket

from mavlink_bridge import dialect
from mavlink_bridge.link import MavLink

mavlink = dialect.mavlink


def _peer():
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    peer.settimeout(2.0)
    return peer


def _expected(mav, name, *args):
    return bytes(getattr(mav, f"{name}_encode")(*args).pack(mav))


def test_fast_frames_are_pymavlink_frames_byte_for_byte_on_every_output():
    peer, gcs = _peer(), _peer()
    link = MavLink(f"udpout:127.0.0.1:{peer.getsockname()[1]}",
                   outputs=[f"udpout:127.0.0.1:{gcs.getsockname()[1]}"])
    link.set_system_id(42)
    # reference: pymavlink's own packing, same ids, sequence followed per link
    ref = [mavlink.MAVLink(None, srcSystem=42, srcComponent=191) for _ in range(2)]
    rates = (0.01, -0.02, 0.5)
    cases = [  # (our call, pymavlink encode name, its arguments)
        (lambda: link.send_attitude(123456, 0.1, -0.2, 3.0, rates),
         "attitude", (123456, 0.1, -0.2, 3.0, *rates)),
        (lambda: link.send_attitude(7, 0.1, 0.2, math.nan, rates),  # no heading: NaN yaw
         "attitude", (7, 0.1, 0.2, math.nan, *rates)),
        (lambda: link.send_attitude(0, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0)),  # all zero: cut to 1 byte
         "attitude", (0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)),
        (lambda: link.send_attitude_quaternion(99, (0.9, 0.1, -0.3, 0.2), rates),
         "attitude_quaternion", (99, 0.9, 0.1, -0.3, 0.2, *rates)),
        (lambda: link.send_named_float(4_000_000_000, "ias", 21.5),
         "named_value_float", (4_000_000_000, b"ias", 21.5)),
        (lambda: link.send_named_float(5, "a_long_name_cut", -1e-7),  # > 10 chars: cut, as pymavlink
         "named_value_float", (5, b"a_long_name_cut", -1e-7)),
        (lambda: link.send_named_int(5, "hlth_fail", 0x2A),
         "named_value_int", (5, b"hlth_fail", 0x2A)),
    ]
    try:
        for round_ in range(40):  # 280 frames: the 8-bit sequence wraps
            for send, name, args in cases:
                assert send()
                for sock, mav in ((peer, ref[0]), (gcs, ref[1])):
                    got, _ = sock.recvfrom(4096)
                    assert got == _expected(mav, name, *args), (round_, name, args)
                    mav.seq = (mav.seq + 1) % 256
        assert link.counters["sent_ATTITUDE"] == 120 and link.counters["sent_NAMED_VALUE_INT"] == 40
        assert link.conn.mav.seq == (40 * len(cases)) % 256
        assert link.conn.mav.total_packets_sent == 40 * len(cases)
        # and a parser reads them back (CRC_EXTRA right)
        link.send_attitude(11, 0.25, -0.5, 1.0, rates)
        msg = mavlink.MAVLink(None).parse_buffer(peer.recvfrom(4096)[0])[0]
        assert msg.get_type() == "ATTITUDE" and msg.time_boot_ms == 11 and msg.pitch == -0.5
    finally:
        link.close()
        peer.close()
        gcs.close()


def test_out_of_range_field_is_a_counted_send_error_not_a_crash():
    peer = _peer()
    link = MavLink(f"udpout:127.0.0.1:{peer.getsockname()[1]}")
    link.set_system_id(1)
    try:
        assert not link.send_attitude(-5, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0))  # uint32 time < 0
        assert link.counters["send_errors"] == 1 and link.conn.mav.seq == 0
        assert link.send_attitude(5, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0))  # the next one goes
    finally:
        link.close()
        peer.close()


def test_signed_link_signs_fast_frames_through_pymavlink():
    key = bytes(range(32))
    peer = _peer()
    link = MavLink(f"udpout:127.0.0.1:{peer.getsockname()[1]}", signing_key=key)
    link.set_system_id(3)
    rx = mavlink.MAVLink(None)
    rx.signing.secret_key = key
    rx.signing.allow_unsigned_callback = None  # reject anything unsigned
    try:
        assert link.send_attitude(10, 0.1, 0.2, 0.3, (0.0, 0.0, 0.0))
        assert link.send_named_float(10, "ias", 3.0)
        got = [rx.parse_buffer(peer.recvfrom(4096)[0])[0] for _ in range(2)]
        assert [m.get_type() for m in got] == ["ATTITUDE", "NAMED_VALUE_FLOAT"]
        assert all(m.get_signed() for m in got) and rx.signing.goodsig_count == 2
    finally:
        link.close()
        peer.close()
