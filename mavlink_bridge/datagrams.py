"""UDP datagram helpers of the live link: the kernel's arrival stamps, a bigger
receive buffer, and a datagram's message id read from its header alone."""

from __future__ import annotations

import socket
import struct
import sys
from typing import Optional


#: Linux's SO_TIMESTAMPNS (= SCM_TIMESTAMPNS; asm-generic, x86 and ARM alike), which the
#: socket module does not name
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
_TIMESPEC = struct.Struct("@qq")
_STAMP_SPACE = socket.CMSG_SPACE(_TIMESPEC.size) if hasattr(socket, "CMSG_SPACE") else 0
#: a kernel stamp older than this (a step of the real-time clock) is not used
MAX_STAMP_AGE_S = 30.0


def _single_frame_id(data: bytes) -> Optional[int]:
    """The message id of a datagram that is exactly one MAVLink frame (by its header's
    length; v2 signed or not, v1), else None (several frames, garbage: parse it all)."""
    n = len(data)
    if n >= 12 and data[0] == 0xFD:
        if n == 12 + data[1] + (13 if data[2] & 0x01 else 0):
            return data[7] | data[8] << 8 | data[9] << 16
    elif n >= 8 and data[0] == 0xFE and n == 8 + data[1]:
        return data[5]
    return None


def _enable_arrival_stamps(sock) -> bool:
    """Ask the kernel to stamp every datagram's arrival (Linux); False where it cannot."""
    if not sys.platform.startswith("linux") or not _STAMP_SPACE:
        return False
    try:
        sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        return True
    except OSError:
        return False


def _arrival(anc, to_clock: float, now: float) -> float:
    """A datagram's arrival on the caller's clock from its SCM_TIMESTAMPNS, else ``now``."""
    for level, kind, raw in anc:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(raw) >= _TIMESPEC.size:
            sec, nsec = _TIMESPEC.unpack_from(raw)
            t = sec + 1e-9 * nsec + to_clock
            return t if now - MAX_STAMP_AGE_S <= t <= now else now
    return now


def _enlarge_udp_buffer(conn, size: int = 1 << 20) -> None:
    """Bigger UDP receive buffer: ~1 kB of kernel memory per datagram means the
    default (~200 kB) overflows after a fraction of a second of scheduling stall at a
    few hundred messages/s. The kernel caps it at net.core.rmem_max."""
    port = getattr(conn, "port", None)
    if isinstance(port, socket.socket) and port.type == socket.SOCK_DGRAM:
        try:
            port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, size)
        except OSError:
            pass
