"""MAVLink 2 frames packed without pymavlink's message objects: what the service sends
most (every fast epoch's ATTITUDE, every NAMED_VALUE), used by ``MavLink._send_fields``."""

from __future__ import annotations

import struct

from . import dialect

mavlink = dialect.mavlink

#: MAVLink 2 header (magic, len, incompat, compat, seq, sysid, compid, msgid low 16, high 8)
_V2_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")


def _fast_layout(name: str):
    cls = mavlink.mavlink_map[getattr(mavlink, f"MAVLINK_MSG_ID_{name}")]
    return cls.id, cls.crc_extra, cls.unpacker


#: what we send most (every fast epoch, every NAMED_VALUE): packed from the payload
#: struct without a message object (``MavLink._send_fields``); the rest via pymavlink
FAST_FRAMES = {name: _fast_layout(name) for name in
               ("ATTITUDE", "ATTITUDE_QUATERNION", "NAMED_VALUE_FLOAT", "NAMED_VALUE_INT")}


def v2_frame(mav, msg_id: int, crc_extra: int, payload: bytes) -> bytes:
    """An unsigned MAVLink 2 frame from ``mav``'s sequence and ids, byte for byte as
    pymavlink's ``MAVLink_message.pack`` builds it (trailing zero bytes of the payload
    cut, at least one kept; CRC-16/MCRF4XX over header, payload and CRC_EXTRA) — about
    a third of its cost, which creates a header object, a byte array and a CRC object
    per frame. Tested against pymavlink's bytes (tests/test_link_fast_frames.py)."""
    body = payload.rstrip(b"\0") or payload[:1]
    header = _V2_HEADER.pack(253, len(body), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
                             msg_id & 0xFFFF, msg_id >> 16)
    crc = mavlink.x25crc(header[1:] + body)
    crc.accumulate(bytes((crc_extra,)))
    return header + body + _CRC.pack(crc.crc)
