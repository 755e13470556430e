"""The main loop reading a ``udpin`` link itself (``PolledInput``, issue 15): every
frame in arrival order, the keep-alive thread draining the socket while the loop is
busy, the oldest frames dropped and counted beyond the inbox size. Real MAVLink bytes
over loopback UDP."""

from __future__ import annotations

import socket
import time
from collections import Counter
from types import SimpleNamespace

from companion.service import runtime
from companion.service.runtime import PolledInput
from companion.testing.processes import free_ports
from mavlink_bridge import dialect
from mavlink_bridge.link import MavLink

mavlink = dialect.mavlink


def _imu(i):
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.seq = i % 256
    return bytes(mav.raw_imu_encode(1000 * i, i, 0, -1000, 0, 0, 0, 0, 0, 0).pack(mav))


def _setup():
    port = free_ports()[0]
    link = MavLink(f"udpin:127.0.0.1:{port}")
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    return link, peer, ("127.0.0.1", port)


def _times(batch):
    return [m.time_usec // 1000 for m, _ in batch if m.get_type() == "RAW_IMU"]


def _wait_readable(link):
    assert link.wait_readable(2.0)
    time.sleep(0.05)  # every datagram sent is in the socket


def test_main_loop_reads_every_waiting_frame_in_order_with_its_arrival_time():
    link, peer, dest = _setup()
    source = PolledInput(link, SimpleNamespace(counters=Counter()))
    try:
        assert link.pollable
        assert source.take(0.01) == []  # a quiet link: nothing, after the timeout
        t0 = time.monotonic()
        peer.sendto(_imu(0) + _imu(1), dest)  # two frames in one datagram
        peer.sendto(b"\x00\x11garbage", dest)
        peer.sendto(_imu(2), dest)
        _wait_readable(link)
        batch = source.take(0.5)
        assert _times(batch) == [0, 1, 2]
        assert all(t0 <= t_rx <= time.monotonic() for _, t_rx in batch)
        assert link.counters["bad_data"] >= 1  # counted, never raised
        assert source.take(0.01) == [] and source.depth() == 0
    finally:
        link.close()
        peer.close()


def test_busy_main_loop_keepalive_drains_the_socket_and_order_is_kept():
    link, peer, dest = _setup()
    engine = SimpleNamespace(counters=Counter())
    try:
        for i in range(6):
            peer.sendto(_imu(i), dest)
        _wait_readable(link)
        source = PolledInput(link, engine, size=4)  # (as if the main loop had just polled)
        source.standby(time.monotonic())  # polled recently: leaves the socket to the loop
        assert source.depth() == 0
        time.sleep(runtime.STANDBY_S + 0.01)  # the main loop is "busy"
        source.standby(time.monotonic())
        assert source.depth() == 4  # drained, the 2 oldest dropped and counted
        assert engine.counters["inbox_dropped_oldest"] == 2
        for i in range(6, 8):  # more arrive before the loop is back
            peer.sendto(_imu(i), dest)
        _wait_readable(link)
        batch = source.take(0.5)  # the inbox first, then the socket: arrival order
        assert _times(batch) == [2, 3, 4, 5, 6, 7]
        stamps = [t for _, t in batch]
        assert stamps == sorted(stamps)
    finally:
        link.close()
        peer.close()


def test_a_datagram_read_late_keeps_its_arrival_time():
    """A frame that waited in the socket while the pipeline was busy is stamped with
    its arrival (the kernel's SO_TIMESTAMPNS), not with the time it was read."""
    link, peer, dest = _setup()
    source = PolledInput(link, SimpleNamespace(counters=Counter()))
    try:
        assert link.kernel_stamps  # Linux
        sent = time.monotonic()
        peer.sendto(_imu(0), dest)
        time.sleep(0.3)  # "busy"
        read = time.monotonic()
        (msg, t_rx), = source.take(0.5)
        assert msg.get_type() == "RAW_IMU"
        assert sent - 0.002 <= t_rx <= sent + 0.1 < read
    finally:
        link.close()
        peer.close()
