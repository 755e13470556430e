"""``MavLink.batch``: the frames of one output burst (the NAMED_VALUE set, the ATTITUDE
pair) leave in a few datagrams instead of one each (issue 15: a syscall per frame), in
sequence order, each datagram ≤ BATCH_BYTES; a frame sent through pymavlink inside the
batch (HEARTBEAT, STATUSTEXT) flushes it first. Real MAVLink bytes over loopback UDP."""

from __future__ import annotations

import socket
import time

from companion.testing.processes import free_ports
from mavlink_bridge import dialect
from mavlink_bridge.link import BATCH_BYTES, MavLink

mavlink = dialect.mavlink


def _setup():
    port = free_ports()[0]
    link = MavLink(f"udpin:127.0.0.1:{port}")
    link.set_system_id(1)
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    peer.sendto(bytes(mav.heartbeat_encode(1, 3, 0, 0, 4).pack(mav)), ("127.0.0.1", port))
    assert link.wait_readable(2.0)
    link.read_datagrams([])  # the peer is known now: replies go to it
    peer.settimeout(0.5)
    return link, peer


def _datagrams(peer):
    time.sleep(0.05)
    out = []
    while True:
        try:
            out.append(peer.recv(65535))
        except (socket.timeout, BlockingIOError):
            return out
        peer.settimeout(0.05)


def _frames(datagrams):
    rx = mavlink.MAVLink(None)
    return [m for d in datagrams for m in rx.parse_buffer(d) or []]


def test_a_batch_leaves_in_few_datagrams_in_sequence_order():
    link, peer = _setup()
    try:
        with link.batch():
            for i in range(60):
                assert link.send_named_float(1000, f"v{i}", float(i))
            link.send_attitude(1000, 0.1, 0.2, 0.3, (0.0, 0.0, 0.0))
            link.send_attitude_quaternion(1000, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
            assert _datagrams(peer) == []  # nothing left before the batch ends
        grams = _datagrams(peer)
        frames = _frames(grams)
        assert [m.get_type() for m in frames] == ["NAMED_VALUE_FLOAT"] * 60 + [
            "ATTITUDE", "ATTITUDE_QUATERNION"]
        assert [m.value for m in frames[:60]] == [float(i) for i in range(60)]
        seqs = [m.get_seq() for m in frames]
        assert seqs == [(seqs[0] + k) % 256 for k in range(len(seqs))]
        assert 2 <= len(grams) <= 4 and all(len(g) <= BATCH_BYTES for g in grams)
        assert link.counters["sent_NAMED_VALUE_FLOAT"] == 60
        # outside a batch: a datagram per frame, as before
        link.send_attitude(1001, 0.1, 0.2, 0.3, (0.0, 0.0, 0.0))
        link.send_named_int(1001, "n", 3)
        assert len(_datagrams(peer)) == 2
    finally:
        link.close()
        peer.close()


def test_a_pymavlink_frame_inside_a_batch_flushes_it_first():
    link, peer = _setup()
    try:
        with link.batch():
            link.send_named_float(1000, "a", 1.0)
            link.send_named_float(1000, "b", 2.0)
            link.send_heartbeat(4)  # (the keep-alive thread's, or a STATUSTEXT)
            link.send_named_float(1000, "c", 3.0)
        frames = _frames(_datagrams(peer))
        assert [m.get_type() for m in frames] == ["NAMED_VALUE_FLOAT"] * 2 + [
            "HEARTBEAT", "NAMED_VALUE_FLOAT"]
        seqs = [m.get_seq() for m in frames]
        assert seqs == [(seqs[0] + k) % 256 for k in range(4)]
    finally:
        link.close()
        peer.close()


def test_a_polled_link_drops_frames_of_unread_streams_unparsed():
    from companion.service.engine import Engine
    from companion.config import load_config

    port = free_ports()[0]
    link = MavLink(f"udpin:127.0.0.1:{port}")
    link.only_messages(Engine(load_config()).decoder.message_types)
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    try:
        v1, v2 = True, False
        unused = [(mav.meminfo_encode(100, 200), v2), (mav.sys_status_encode(*[0] * 13), v2),
                  (mav.meminfo_encode(100, 200), v1)]
        used = [(mav.raw_imu_encode(1000, 1, 2, 3, 4, 5, 6, 7, 8, 9), v2),
                (mav.raw_imu_encode(2000, 1, 2, 3, 4, 5, 6, 7, 8, 9), v1),
                (mav.heartbeat_encode(1, 3, 0, 0, 4), v2)]
        for m, as_v1 in unused + used:
            frame = bytes(m.pack(mav, force_mavlink1=as_v1))
            assert frame[0] == (0xFE if as_v1 else 0xFD)
            peer.sendto(frame, ("127.0.0.1", port))
        # two frames in one datagram (an unused one first) are both parsed, as before
        pair = bytes(mav.meminfo_encode(1, 2).pack(mav)) + bytes(
            mav.raw_imu_encode(3000, 1, 2, 3, 4, 5, 6, 7, 8, 9).pack(mav))
        peer.sendto(pair, ("127.0.0.1", port))
        assert link.wait_readable(2.0)
        time.sleep(0.05)
        batch = []
        link.read_datagrams(batch)
        types = [m.get_type() for m, _ in batch]
        assert types == ["RAW_IMU", "RAW_IMU", "HEARTBEAT", "MEMINFO", "RAW_IMU"]
        assert [m.time_usec for m, _ in batch if m.get_type() == "RAW_IMU"] == [1000, 2000, 3000]
        assert link.counters["skipped_unused"] == 3
    finally:
        link.close()
        peer.close()
