"""Cut real .tlog files for tests and benchmarks: original frames, original times."""

from __future__ import annotations

import struct


def tlog_excerpt(src, dst, start_s, length_s):
    """A valid .tlog holding [start, start+length) s of ``src`` (original frames)."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(src), dialect="ardupilotmega", robust_parsing=True)
    t0 = None
    with open(dst, "wb") as f:
        while True:
            msg = conn.recv_msg()
            if msg is None:
                break
            if msg.get_type() == "BAD_DATA":
                continue
            t0 = msg._timestamp if t0 is None else t0
            rel = msg._timestamp - t0
            if start_s <= rel < start_s + length_s:
                f.write(struct.pack(">Q", int(msg._timestamp * 1e6)) + bytes(msg.get_msgbuf()))
            elif rel >= start_s + length_s:
                break
    return dst
