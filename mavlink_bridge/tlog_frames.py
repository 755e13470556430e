"""A fast reader for the clean part of a ``.tlog``: the same messages as pymavlink's
``mavlogfile`` reader, with a fraction of its per-message Python (issue 15).

pymavlink reads a tlog record by record through two ``read`` calls, a growing
parse buffer and a generic ``decode`` that re-derives each message type's layout
and calls the class constructor: about 20 µs a message here, half the cost of a
10 Hz replay's input. This module maps the file and walks its records:

* a record is taken only when pymavlink would parse it the same way as a clean
  frame: a MAVLink 1 or 2 marker right after the 8-byte time stamp, no signature,
  no unknown incompatibility flag, a known message id, a good CRC (pymavlink's own
  ``x25crc``, with the type's CRC extra), the whole frame in the file, and no
  shorter than the bytes pymavlink's parser reads ahead (8 after a MAVLink 1
  frame, 12 after a MAVLink 2 one);
* the message is a genuine pymavlink message object, with the attributes
  pymavlink's ``decode`` and ``post_message`` (the replay's, ``logs.py``) give it
  (``tests/test_tlog_frames.py`` compares them on the real and simulated logs);
* with ``only`` (a set of message type names), a clean record of any other type is
  checked the same way but comes out as a :class:`SkippedMessage` (its type name and
  receive time, no fields): what a reader that decodes a few types needs, at a third of
  the cost (the real 10 Hz log is two thirds messages the decoder ignores);
* at the first record that is anything else (a corrupt or truncated frame, a
  signed one …) it hands the rest of the file to pymavlink, positioned where
  pymavlink itself would be, so robust parsing, BAD_DATA and the resynchronisation
  on the next good time stamp stay pymavlink's.
"""

from __future__ import annotations

import mmap
import struct
from typing import Callable, Collection, Dict, Iterator, Optional, Tuple

_TS = struct.Struct(">Q")
_V2_HEADER = struct.Struct("<BBBBBBHB")  # after the marker: len, flags, seq, ids, msgid
_V1_HEADER = struct.Struct("<BBBBB")
_V1, _V2 = 0xFE, 0xFD
_HEADER_V1, _HEADER_V2 = 6, 10


class _Plan:
    """How one message type is decoded (what pymavlink's ``decode`` works out anew
    for every message): its class, payload struct and field order."""

    __slots__ = ("cls", "name", "skip", "unpack", "size", "extra", "names", "base")

    def __init__(self, cls, only: Optional[frozenset] = None):
        self.cls = cls
        self.unpack = cls.unpacker.unpack
        self.size = cls.unpacker.size
        self.extra = bytes((cls.crc_extra,))
        simple = sum(cls.lengths) == len(cls.lengths) and \
            not any(t.startswith("char") for t in cls.fieldtypes)
        #: the field names in wire order (pymavlink: tlist[i] = t[orders[i]]); None for a
        #: type with arrays or strings, built by pymavlink's own logic
        self.names = tuple(cls.fieldnames[cls.orders.index(j)] for j in range(len(cls.orders))) \
            if simple else None
        #: the private attributes every message of the type starts with
        self.base = _base_attrs(cls)
        self.name = self.base.get("_type", cls.msgname)  # what get_type() answers
        #: a type the reader was not asked for: a SkippedMessage, not a message object
        self.skip = only is not None and self.name not in only


class FastTlogReader:
    """Iterates ``msg`` of a tlog opened by pymavlink's ``mavlogfile`` ``conn``: the
    clean records itself, any other through ``conn.recv_msg`` (see the module doc).

    ``post_message(msg)`` is called for every message, as ``recv_msg`` calls it;
    ``on_error(exc)`` for an exception out of pymavlink's ``recv_msg`` (True: read
    on, False: stop)."""

    def __init__(self, conn, mavlink_module, post_message: Callable,
                 on_error: Callable[[Exception], bool], only: Optional[Collection[str]] = None):
        """``only``: the message types to build (see the module doc); None = all."""
        self.conn = conn
        self.only = None if only is None else frozenset(only)
        self.post_message = post_message
        self.on_error = on_error
        self._mod = mavlink_module
        self._plans: Dict[int, Optional[_Plan]] = {}
        self._header = mavlink_module.MAVLink_header
        mcrf4xx = getattr(mavlink_module, "mcrf4xx", None)
        x25 = mavlink_module.x25crc
        #: CRC-16/MCRF4XX of a byte string: fastcrc's function (its initial value is
        #: pymavlink's 0xFFFF), as pymavlink's x25crc uses it
        self._crc = mcrf4xx if mcrf4xx is not None else (lambda b: x25(b).crc)
        #: records read here, and by pymavlink (anything not clean, and what follows
        #: until pymavlink stands at a record boundary again)
        self.fast_messages = 0
        self.pymavlink_messages = 0
        #: why pymavlink took over, per reason
        self.handovers: Dict[str, int] = {}
        # mapped, not read: a log of hours costs no memory of its size
        try:
            self._data = mmap.mmap(conn.f.fileno(), 0, access=mmap.ACCESS_READ)
        except (ValueError, OSError):  # an empty file cannot be mapped
            self._data = b""
        #: file offset of the next record while this reader reads (None: pymavlink does)
        self._pos: Optional[int] = 0

    @property
    def bytes_read(self) -> int:
        """How far into the file the reading is (for a progress bar)."""
        return self._pos if self._pos is not None else self.conn.f.tell()

    def close(self) -> None:
        """Release the file mapping (also done at the end of the file)."""
        data, self._data = self._data, b""
        if isinstance(data, mmap.mmap):
            data.close()

    def _plan(self, msg_id: int) -> Optional[_Plan]:
        plan = self._plans.get(msg_id, False)
        if plan is False:
            cls = self._mod.mavlink_map.get(msg_id)
            try:
                plan = _Plan(cls, self.only) if cls is not None else None
            except Exception:  # noqa: BLE001 - a type this reader cannot lay out: pymavlink's
                plan = None
            self._plans[msg_id] = plan
        return plan

    def __iter__(self) -> Iterator:
        conn = self.conn
        mav = conn.mav
        pos, ahead = 0, mav.expected_length  # what pymavlink's parser reads first
        while True:
            yield from self._fast(pos, ahead)
            pos, ahead = self._stop
            if pos is None:
                self.close()
                return
            # pymavlink goes on from where it would stand after the last good record
            # (parse buffer empty, expecting the header length of that record's version)
            self._pos = None
            conn.f.seek(pos)
            mav.buf = bytearray()
            mav.buf_index = 0
            mav.expected_length = ahead
            if self.fast_messages:
                conn.first_byte = False  # pymavlink looked at the first frame's marker
            while True:
                try:
                    msg = conn.recv_msg()
                except Exception as exc:  # noqa: BLE001 - third-party parser on untrusted bytes
                    if self.on_error(exc):
                        continue
                    self.close()
                    return
                if msg is None:
                    self.close()
                    return
                self.pymavlink_messages += 1
                yield msg
                if msg.get_type() != "BAD_DATA" and mav.buf_len() == 0:
                    break  # at a record boundary again, no resynchronisation pending
            pos, ahead = conn.f.tell(), mav.expected_length
            self._pos = pos

    def _fast(self, pos: int, ahead: int) -> Iterator:
        """Clean records from ``pos``; sets ``_stop`` to ``(position, read-ahead)``
        of the first other one, or ``(None, None)`` at the end of the file."""
        data = self._data
        n = len(data)
        conn, post = self.conn, self.post_message
        crc_of, header_cls, plans = self._crc, self._header, self._plans
        unpack_v2, unpack_v1, unpack_ts = _V2_HEADER.unpack_from, _V1_HEADER.unpack_from, \
            _TS.unpack_from
        while True:
            if pos + 8 > n:
                self._stop = (None, None) if pos >= n else (pos, ahead)
                if pos < n:
                    self._handover("cut-off time stamp")
                return
            start = pos + 8
            magic = data[start] if start < n else None
            if magic == _V2 and start + 10 <= n:
                mlen, incompat, compat, seq, sysid, compid, lo, hi = unpack_v2(data, start + 1)
                msg_id = lo | (hi << 16)
                hlen = _HEADER_V2
                if incompat:
                    self._handover("signed or incompatible frame")
                    break
            elif magic == _V1 and start + 6 <= n:
                mlen, seq, sysid, compid, msg_id = unpack_v1(data, start + 1)
                incompat = compat = 0
                hlen = _HEADER_V1
            else:
                self._handover("no MAVLink frame after the time stamp")
                break
            flen = hlen + mlen + 2
            end = start + flen
            plan = plans.get(msg_id, False)
            if plan is False:
                plan = self._plan(msg_id)
            if end > n:
                self._handover("truncated frame")
                break
            if flen < ahead:
                # pymavlink's parser would read into the next record's time stamp
                self._handover("frame shorter than the parser's read-ahead")
                break
            if plan is None:
                self._handover("unknown message id (or a type left to pymavlink)")
                break
            if crc_of(data[start + 1:end - 2] + plan.extra) != (data[end - 2] | (data[end - 1] << 8)):
                self._handover("CRC mismatch")
                break
            (tusec,) = unpack_ts(data, pos)
            frame = data[start:end]
            if plan.skip:
                msg = SkippedMessage(plan.name)
            elif plan.names is None:
                msg = _build_generic(plan, frame, hlen, mlen, msg_id, incompat, compat, seq,
                                     sysid, compid, header_cls)
            else:  # no arrays, no strings: the fields straight from the payload
                size = plan.size
                payload = frame[hlen:hlen + mlen]
                if mlen != size:  # MAVLink 2 cuts trailing zeros; extensions unknown here
                    payload = payload + bytes(size - mlen) if mlen < size else payload[:size]
                cls = plan.cls
                msg = cls.__new__(cls)
                d = msg.__dict__
                d.update(plan.base)
                d.update(zip(plan.names, plan.unpack(payload)))
                d["_msgbuf"] = buf = bytearray(frame)
                d["_payload"] = buf[6:-2]  # sic: pymavlink's decode slices at 6 for MAVLink 2 too
                d["_crc"] = frame[-2] | (frame[-1] << 8)
                d["_header"] = header_cls(msg_id, incompat, compat, mlen, seq, sysid, compid)
            conn._timestamp = tusec * 1.0e-6
            conn._link = tusec & 0x3
            post(msg)
            self.fast_messages += 1
            ahead = hlen + 2
            self._pos = pos = end
            yield msg
        self._stop = (pos, ahead)

    def _handover(self, why: str) -> None:
        self.handovers[why] = self.handovers.get(why, 0) + 1


class SkippedMessage:
    """A clean record of a type :class:`FastTlogReader` was not asked to build: its
    type name and (set by ``post_message``) its receive time and link."""

    __slots__ = ("_type", "_timestamp", "_link")

    def __init__(self, msg_type: str):
        self._type = msg_type

    def get_type(self) -> str:
        return self._type

    def __repr__(self) -> str:
        return f"SkippedMessage({self._type})"


def _base_attrs(cls) -> dict:
    """What ``MAVLink_message.__init__`` and the type's ``__init__`` set besides the
    fields (``_header`` and the buffers are set per message)."""
    probe = _probe(cls)
    return {k: v for k, v in vars(probe).items()
            if k.startswith("_") and k not in ("_header", "_msgbuf", "_payload", "_crc")}


def _probe(cls):
    """One instance of ``cls`` made by its constructor (zero fields), to learn its
    private attributes."""
    zeros = []
    for name, ftype, length in zip(cls.fieldnames, cls.fieldtypes, _lengths_by_name(cls)):
        if ftype.startswith("char"):
            zeros.append(b"")
        elif length > 1:
            zeros.append([0] * length)
        else:
            zeros.append(0)
    return cls(*zeros)


def _lengths_by_name(cls) -> Tuple[int, ...]:
    # lengths are in wire order; fieldnames in declaration order
    return tuple(cls.lengths[cls.orders[i]] if cls.lengths else 1 for i in range(len(cls.fieldnames)))


def _build_generic(plan, frame, hlen, mlen, msg_id, incompat, compat, seq, sysid, compid,
                   header_cls):
    """pymavlink's own field handling (arrays, strings) and constructor."""
    cls = plan.cls
    payload = frame[hlen:hlen + mlen]
    size = plan.size
    if mlen != size:
        payload = payload + bytes(size - mlen) if mlen < size else payload[:size]
    t = plan.unpack(payload)
    order_map, len_map = cls.orders, cls.lengths
    if sum(len_map) == len(len_map):
        tlist = [t[order_map[i]] for i in range(len(t))]
    else:
        tlist = []
        for i in range(len(order_map)):
            order = order_map[i]
            L = len_map[order]
            tip = sum(len_map[:order])
            field = t[tip]
            if L == 1 or isinstance(field, bytes):
                tlist.append(field)
            else:
                tlist.append(list(t[tip:tip + L]))
    for i, elem in enumerate(tlist):
        if isinstance(elem, bytes):
            tlist[i] = elem.rstrip(b"\x00")
    msg = cls(*tlist)
    msg._signed = False
    msg._msgbuf = buf = bytearray(frame)
    msg._payload = buf[6:-2]  # sic, as pymavlink
    msg._crc = frame[-2] | (frame[-1] << 8)
    msg._header = header_cls(msg_id, incompat, compat, mlen, seq, sysid, compid)
    return msg
