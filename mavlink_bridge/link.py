"""The live MAVLink link of the service: connection, identity, stream requests,
HEARTBEAT, publishing and MAVLink 2 signing.

* Connection strings are pymavlink's: ``udpin:0.0.0.0:14550``, ``udpout:host:port``,
  ``tcp:host:port``, ``tcpin:…``, or a serial device ``/dev/ttyAMA0,921600`` (pyserial).
* Outputs: the first URL is the input link (also used for output: a ``udpin`` answers
  every peer that sent to it); ``outputs`` are more connections every published frame
  goes out on too (``--mavlink-out``), e.g. a GCS or a router's input. Each output
  keeps its own sequence numbers, as MAVLink wants per link.
* The project dialect (:mod:`mavlink_bridge.dialect`, ArduPilot's + COMPANION_SNAPSHOT)
  is used for both directions; outgoing frames are MAVLink 2.
* **Never commands the vehicle.** Every outgoing frame passes :meth:`MavLink._send`,
  which allows only telemetry we publish (:data:`ALLOWED_OUTGOING`) and, as the one
  command, MAV_CMD_SET_MESSAGE_INTERVAL (plus ArduPilot's REQUEST_DATA_STREAM, a
  stream-rate request). Anything else raises :class:`ForbiddenMessage`.
* Signing: the 32-byte secret comes from a file that must be readable by its owner
  only (mode ``0o600`` or stricter), as 64 hex characters or 32 raw bytes. With
  ``require`` set, unsigned and wrongly signed frames are rejected (pymavlink turns
  them into BAD_DATA; :attr:`MavLink.counters` counts them).
"""

from __future__ import annotations

import logging
import math
import select
import struct
import threading
import time
from collections import Counter, deque
from contextlib import contextmanager
from typing import Iterable, Optional, Sequence

from . import dialect
# split out of this module (its size); the names stay importable from here
from .connection_url import _require_pyserial, split_serial  # noqa: F401
from .datagrams import (MAX_STAMP_AGE_S, SO_TIMESTAMPNS, _arrival,  # noqa: F401
                        _enable_arrival_stamps, _enlarge_udp_buffer, _single_frame_id,
                        _STAMP_SPACE, _TIMESPEC)
from .signing_key import SigningKeyError, load_signing_key  # noqa: F401
from .fast_frames import FAST_FRAMES, v2_frame
from .streams import (ARDUPILOT_MESSAGES, ARDUPILOT_STREAMS, IMU_MESSAGES,  # noqa: F401
                      OTHER_MESSAGES, PX4_MESSAGES, data_stream_requests, stream_requests)

log = logging.getLogger(__name__)

mavutil = dialect.use()
mavlink = dialect.mavlink

MAV_COMP_ID_ONBOARD_COMPUTER = 191
MAV_TYPE_ONBOARD_CONTROLLER = mavlink.MAV_TYPE_ONBOARD_CONTROLLER  # 18
MAV_AUTOPILOT_INVALID = mavlink.MAV_AUTOPILOT_INVALID  # 8
MAV_AUTOPILOT_ARDUPILOTMEGA = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA  # 3
MAV_AUTOPILOT_PX4 = mavlink.MAV_AUTOPILOT_PX4  # 12

#: messages we publish; nothing else leaves the service (see module docstring)
ALLOWED_OUTGOING = frozenset({
    "HEARTBEAT", "ATTITUDE", "ATTITUDE_QUATERNION", "NAMED_VALUE_FLOAT", "NAMED_VALUE_INT",
    "STATUSTEXT", "COMPANION_SNAPSHOT", "COMMAND_LONG", "REQUEST_DATA_STREAM",
})
#: the only commands we send: telemetry-rate requests, never vehicle control
ALLOWED_COMMANDS = frozenset({mavlink.MAV_CMD_SET_MESSAGE_INTERVAL})

_SENT_KEY = {name: f"sent_{name}" for name in FAST_FRAMES}
#: most bytes of frames joined into one write by ``MavLink.batch`` (one UDP datagram
#: under a 1500-byte Ethernet MTU: IPv4 + UDP headers take 28)
BATCH_BYTES = 1400


def _swap_last_two(encode):
    """``encode(t, name, value)`` called with the wire order ``(t, value, name)``."""
    return lambda t, value, name: encode(t, name, value)


class ForbiddenMessage(RuntimeError):
    """Something tried to send a message the service must never send."""


class MavLink:
    """One MAVLink connection as the service uses it."""

    def __init__(self, url: str, component_id: int = MAV_COMP_ID_ONBOARD_COMPUTER,
                 system_id: int = 0, signing_key: Optional[bytes] = None,
                 signing_require: bool = True, signing_link_id: int = 0,
                 outputs: Sequence[str] = (),
                 flags: Sequence[str] = ("--mavlink", "--mavlink-out")):
        """``flags``: how the caller's command line names the first URL and the outputs
        (in messages about one that does not open)."""
        self.url = url
        self.component_id = component_id
        self.system_id = system_id  # 0 until set from the autopilot (set_system_id)
        self.counters: Counter = Counter()
        # heartbeats come from the keep-alive thread; re-entrant for batch()
        self._send_lock = threading.RLock()
        #: per connection, the frames of the open batch() (None: none open)
        self._pending: Optional[list] = None
        self.signing = signing_key is not None
        self._signing = (signing_key, signing_require, signing_link_id)
        self.conns = []
        for i, u in enumerate((url, *outputs)):
            try:
                self.conns.append(self._open(u))
            except (OSError, ValueError) as exc:  # name the URL that failed; free the others
                for conn in self.conns:
                    conn.close()
                flag = flags[min(i, 1)]
                if isinstance(exc, ValueError):  # pymavlink's own syntax check: never opens
                    raise ValueError(f"{flag} {u!r}: {exc}") from exc
                raise OSError(f"cannot open {flag} {u}: {exc}") from exc
        self.conn = self.conns[0]
        self.mav = self.conn.mav
        #: frames of a datagram not handed out yet (``_recv_datagram``)
        self._backlog: deque = deque()
        self._datagrams = (isinstance(self.conn, mavutil.mavudp) and self.conn.udp_server
                           and signing_key is None)
        #: the kernel stamps each datagram's arrival (read_datagrams)
        self.kernel_stamps = bool(self._datagrams) and _enable_arrival_stamps(self.conn.port)
        #: message ids worth parsing on a polled link (None: all); see only_messages()
        self._wanted_ids: Optional[frozenset] = None

    def only_messages(self, types: Iterable[str]) -> None:
        """Parse only these message types (and HEARTBEAT, COMMAND_ACK) on a polled link:
        a datagram holding one whole frame of another type is dropped from its header
        without being parsed (issue 15: an ArduPilot link's SYS_STATUS, MEMINFO, … are
        most of its frames and the pipeline reads none), counted in ``skipped_unused``."""
        names = {*types, "HEARTBEAT", "COMMAND_ACK"}
        self._wanted_ids = frozenset(
            getattr(mavlink, f"MAVLINK_MSG_ID_{n}") for n in names
            if hasattr(mavlink, f"MAVLINK_MSG_ID_{n}"))

    def _open(self, url: str):
        device, baud = split_serial(url)
        kwargs = {"source_system": self.system_id or 1, "source_component": self.component_id,
                  "robust_parsing": True, "dialect": dialect.NAME, "autoreconnect": True}
        if baud is not None:
            kwargs["baud"] = baud
            _require_pyserial(url)
        conn = mavutil.mavlink_connection(device, **kwargs)
        _enlarge_udp_buffer(conn)
        key, require, link_id = self._signing
        if key is not None:
            # allow_unsigned_callback=None with a key: pymavlink rejects every frame
            # without a good signature. Without `require`, accept unsigned ones.
            allow = None if require else (lambda _mav, _msgid: True)
            conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=allow,
                               link_id=link_id)
        return conn

    # -- identity ------------------------------------------------------------
    def set_system_id(self, system_id: int) -> None:
        self.system_id = system_id
        for conn in self.conns:
            conn.mav.srcSystem = system_id

    @property
    def ready(self) -> bool:
        """We have an identity (our system id) and may send."""
        return self.system_id > 0

    # -- receiving -----------------------------------------------------------
    def recv(self, timeout_s: float):
        """The next message, or ``None`` after ``timeout_s``. Never raises on bad input."""
        try:
            if self._backlog:
                msg = self._backlog.popleft()
            elif self._datagrams:
                msg = self._recv_datagram(timeout_s)
            else:
                msg = self.conn.recv_match(blocking=True, timeout=timeout_s)
        except (OSError, mavlink.MAVError, ValueError, TypeError, IndexError, KeyError) as exc:
            self._recv_error(exc)
            time.sleep(min(timeout_s, 0.05))
            return None
        if msg is not None and msg.get_type() == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            self.counters["bad_signature" if "signature" in reason.lower() else "bad_data"] += 1
        return msg

    def _recv_datagram(self, timeout_s: float):
        """``udpin`` without signing (issue 15): wait for one datagram and parse its
        frames, without pymavlink's per-message bookkeeping (``mavfile.post_message``:
        per-system copies of every message, loss statistics; the service reads none of
        them) and without the failed non-blocking read before every wait that
        ``recv_match`` makes. Peers are recorded as pymavlink does, so that replies go to
        every peer that sent to us; a datagram's further frames wait in the backlog."""
        if not self.wait_readable(timeout_s):
            return None
        try:
            data, addr = self.conn.port.recvfrom(65535)
        except (BlockingIOError, ConnectionRefusedError):  # (an ICMP error from a gone peer)
            return None
        msgs = self._parse_datagram(data, addr)
        if not msgs:
            return None
        if len(msgs) > 1:
            self._backlog.extend(msgs[1:])
        return msgs[0]

    @property
    def pollable(self) -> bool:
        """A ``udpin`` link without signing: the caller may wait on it and read every
        waiting datagram itself (:meth:`read_datagrams`) instead of one :meth:`recv` per
        frame (the service's main loop does, without a receiver thread: issue 15)."""
        return bool(self._datagrams)

    def wait_readable(self, timeout_s: float) -> bool:
        """True once a datagram waits (or at once if frames of one are held back)."""
        if self._backlog:
            return True
        try:
            return bool(select.select((self.conn.port,), (), (), timeout_s)[0])
        except (OSError, ValueError):  # closed under us (shutdown)
            return False

    def read_datagrams(self, out: list, clock=time.monotonic) -> int:
        """Append ``(message, receive time)`` for every frame already waiting (never
        blocks: the socket is non-blocking); returns the number of frames added. Never
        raises on bad input. The receive time is ``clock()`` at the datagram's arrival:
        the kernel's stamp (``SO_TIMESTAMPNS``, on the real-time clock, moved onto
        ``clock`` by their difference now), so a datagram read late — after a long
        pipeline step — keeps its arrival time; without kernel stamps (or a stamp that
        makes no sense, e.g. across a step of the real-time clock) the time it is read."""
        n = len(out)
        while self._backlog:  # (left by recv(), which is not mixed with this)
            out.append((self._backlog.popleft(), clock()))
        port = self.conn.port
        stamps = self.kernel_stamps
        now = clock()
        to_clock = now - time.time()
        while True:
            try:
                if stamps:
                    data, anc, _flags, addr = port.recvmsg(65535, _STAMP_SPACE)
                else:
                    data, addr = port.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:  # an ICMP error from a gone peer
                continue
            except OSError as exc:
                self._recv_error(exc)
                break
            t_rx = _arrival(anc, to_clock, now) if stamps else clock()
            for msg in self._parse_datagram(data, addr):
                out.append((msg, t_rx))
        for i in range(n, len(out)):
            if out[i][0].get_type() == "BAD_DATA":
                self.counters["bad_data"] += 1
        return len(out) - n

    def _parse_datagram(self, data: bytes, addr) -> list:
        """The frames of one datagram; its sender becomes a peer (replies go to it)."""
        conn = self.conn
        if addr not in conn.clients:
            conn.clients.add(addr)
        conn.clients_last_alive[addr] = time.time()
        wanted = self._wanted_ids
        if wanted is not None:
            msg_id = _single_frame_id(data)
            if msg_id is not None and msg_id not in wanted:
                self.counters["skipped_unused"] += 1
                return []
        try:
            msgs = conn.mav.parse_buffer(data) or []
        except (mavlink.MAVError, ValueError, TypeError, IndexError, KeyError, struct.error) as exc:
            self._recv_error(exc)
            return []
        return msgs

    def _recv_error(self, exc) -> None:
        self.counters["recv_errors"] += 1
        if self.counters["recv_errors"] == 1:
            log.warning("receive error on %s: %s (further ones counted)", self.url, exc)

    def signing_counters(self) -> dict:
        s = self.mav.signing
        return {"good": s.goodsig_count, "bad": s.badsig_count, "unsigned_accepted": s.unsigned_count,
                "rejected": s.reject_count}

    # -- sending -------------------------------------------------------------
    def _send(self, msg) -> bool:
        mtype = msg.get_type()
        if mtype not in ALLOWED_OUTGOING:
            raise ForbiddenMessage(f"refusing to send {mtype}: the service never commands the vehicle")
        if mtype == "COMMAND_LONG" and msg.command not in ALLOWED_COMMANDS:
            raise ForbiddenMessage(f"refusing to send MAV_CMD {msg.command}: not a telemetry request")
        if not self.ready:
            self.counters["not_sent_no_identity"] += 1
            return False
        sent = False
        with self._send_lock:  # heartbeats come from the keep-alive thread
            if self._pending is not None:
                self._flush()  # what the batch holds leaves first: frames in sequence order
            for conn in self.conns:  # packed per link: each has its own sequence
                try:
                    conn.mav.send(msg)
                    sent = True
                except (OSError, mavlink.MAVError, ValueError, TypeError, OverflowError,
                        struct.error) as exc:
                    self._send_error(exc)
        if sent:
            self.counters[f"sent_{mtype}"] += 1
        return sent

    def _send_fields(self, mtype: str, encode, *fields) -> bool:
        """Send one of FAST_FRAMES from its payload fields (wire order); ``encode`` is
        pymavlink's ``*_encode`` for the same fields, used when signing (pymavlink signs)."""
        if mtype not in ALLOWED_OUTGOING:  # (the same guard as _send's)
            raise ForbiddenMessage(f"refusing to send {mtype}: the service never commands the vehicle")
        if self.signing:
            return self._send(encode(*fields))
        if not self.ready:
            self.counters["not_sent_no_identity"] += 1
            return False
        msg_id, crc_extra, packer = FAST_FRAMES[mtype]
        sent = False
        with self._send_lock:  # heartbeats come from the keep-alive thread
            pending = self._pending
            for i, conn in enumerate(self.conns):  # packed per link: each has its own sequence
                mav = conn.mav
                try:
                    buf = v2_frame(mav, msg_id, crc_extra, packer.pack(*fields))
                    if pending is None:
                        conn.write(buf)
                    else:
                        pending[i].append(buf)
                except (OSError, ValueError, TypeError, OverflowError, struct.error) as exc:
                    self._send_error(exc)
                    continue
                # what pymavlink's MAVLink.send does after writing
                mav.seq = (mav.seq + 1) % 256
                mav.total_packets_sent += 1
                mav.total_bytes_sent += len(buf)
                sent = True
        if sent:
            self.counters[_SENT_KEY[mtype]] += 1
        return sent

    @contextmanager
    def batch(self):
        """The FAST_FRAMES sent inside leave together: joined into writes of up to
        BATCH_BYTES per connection (on UDP one datagram for an ATTITUDE pair or ~40
        NAMED_VALUEs instead of one each: issue 15, a syscall per frame; MAVLink
        receivers parse every frame of a datagram). Other frames flush it first, so
        the frames leave in sequence order; the send lock is held throughout. A frame is
        counted as sent when queued; a failed write is counted in ``send_errors``."""
        with self._send_lock:
            if self._pending is not None:  # nested: the outer batch writes
                yield
                return
            self._pending = [[] for _ in self.conns]
            try:
                yield
            finally:
                self._flush()
                self._pending = None

    def _flush(self) -> None:
        for conn, frames in zip(self.conns, self._pending):
            chunk, size = [], 0
            for buf in frames:
                if size + len(buf) > BATCH_BYTES and chunk:
                    self._write(conn, b"".join(chunk))
                    chunk, size = [], 0
                chunk.append(buf)
                size += len(buf)
            if chunk:
                self._write(conn, b"".join(chunk))
            frames.clear()

    def _write(self, conn, data: bytes) -> None:
        try:
            conn.write(data)
        except (OSError, ValueError) as exc:
            self._send_error(exc)

    def _send_error(self, exc) -> None:
        self.counters["send_errors"] += 1
        if self.counters["send_errors"] == 1:
            log.warning("send error on %s: %s (further ones counted)", self.url, exc)

    def forward(self, buf: bytes) -> None:
        """Another component's frame, unchanged, on every connection (real-time playback
        forwards the vehicle's own frames; the guard above is for what *we* author)."""
        with self._send_lock:
            for conn in self.conns:
                try:
                    conn.write(buf)
                except OSError:
                    self.counters["forward_errors"] += 1
        self.counters["forwarded"] += 1

    def send_heartbeat(self, system_status: int) -> bool:
        return self._send(self.mav.heartbeat_encode(
            MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, int(system_status)))

    def send_attitude(self, time_boot_ms: int, roll: float, pitch: float, yaw: float,
                      rates: Sequence[float]) -> bool:
        return self._send_fields("ATTITUDE", self.mav.attitude_encode, time_boot_ms, roll, pitch,
                                 yaw, *rates)

    def send_attitude_quaternion(self, time_boot_ms: int, q: Sequence[float],
                                 rates: Sequence[float]) -> bool:
        # wire order ends with repr_offset_q[4], zero (pymavlink's default)
        return self._send_fields("ATTITUDE_QUATERNION", self._encode_attitude_quaternion,
                                 time_boot_ms, q[0], q[1], q[2], q[3], *rates, 0.0, 0.0, 0.0, 0.0)

    def _encode_attitude_quaternion(self, t, q1, q2, q3, q4, p, q, r, *repr_offset_q):
        return self.mav.attitude_quaternion_encode(t, q1, q2, q3, q4, p, q, r, list(repr_offset_q))

    def send_named_float(self, time_boot_ms: int, name: str, value: float) -> bool:
        # wire order: time_boot_ms, value, name
        return self._send_fields("NAMED_VALUE_FLOAT", _swap_last_two(self.mav.named_value_float_encode),
                                 time_boot_ms, float(value), name.encode("ascii"))

    def send_named_int(self, time_boot_ms: int, name: str, value: int) -> bool:
        return self._send_fields("NAMED_VALUE_INT", _swap_last_two(self.mav.named_value_int_encode),
                                 time_boot_ms, int(value), name.encode("ascii"))

    def send_statustext(self, severity: int, text: str) -> bool:
        return self._send(self.mav.statustext_encode(int(severity), text[:50].encode("ascii", "replace")))

    def send_snapshot(self, page: dict) -> bool:
        return self._send(self.mav.companion_snapshot_encode(**page))

    # -- stream requests -----------------------------------------------------
    def request_message_intervals(self, target_system: int, target_component: int,
                                  autopilot: Optional[int], imu_rate_hz: float,
                                  other_rate_hz: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL for every message the pipeline reads."""
        sent = 0
        for _name, msg_id, interval_us in stream_requests(autopilot, imu_rate_hz, other_rate_hz):
            cmd = self.mav.command_long_encode(target_system, target_component,
                                               mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                               msg_id, interval_us, 0, 0, 0, 0, 0)
            sent += self._send(cmd)
        return sent

    def request_data_streams(self, target_system: int, target_component: int,
                             imu_rate_hz: float, other_rate_hz: float) -> int:
        """ArduPilot's older stream-rate request (REQUEST_DATA_STREAM), the fallback."""
        sent = 0
        for stream_id, rate in data_stream_requests(imu_rate_hz, other_rate_hz):
            sent += self._send(self.mav.request_data_stream_encode(
                target_system, target_component, stream_id, rate, 1))
        return sent

    def close(self) -> None:
        for conn in self.conns:
            try:
                conn.close()
            except Exception:  # pragma: no cover - closing never matters
                pass


def euler_to_quaternion(roll: float, pitch: float, yaw: float):
    """ZYX (yaw-pitch-roll) Euler angles -> unit quaternion (w, x, y, z), NED->body."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def autopilot_family(autopilot: Optional[int]) -> str:
    return {MAV_AUTOPILOT_ARDUPILOTMEGA: "ardupilot", MAV_AUTOPILOT_PX4: "px4"}.get(autopilot, "other")


def is_autopilot_heartbeat(msg) -> bool:
    """A HEARTBEAT from a vehicle's autopilot (not a GCS, companion, gimbal …)."""
    return (msg.get_type() == "HEARTBEAT" and msg.autopilot != MAV_AUTOPILOT_INVALID
            and msg.type not in (mavlink.MAV_TYPE_GCS, MAV_TYPE_ONBOARD_CONTROLLER))


__all__: Iterable[str] = ("MavLink", "ForbiddenMessage", "SigningKeyError", "load_signing_key",
                          "stream_requests", "data_stream_requests",
                          "euler_to_quaternion", "autopilot_family", "is_autopilot_heartbeat")
