"""Open a recorded log and iterate ``(message, log_time_s)``.

* ``.tlog`` — MAVLink telemetry log: each frame preceded by an 8-byte big-endian
  microsecond UNIX timestamp (the receive time). Parsed by pymavlink with robust
  parsing, so corrupt bytes come out as BAD_DATA and are counted, not fatal.
* ``.bin`` — ArduPilot DataFlash log, read by pymavlink's DFReader.

Anything else pymavlink can open (``udpin:…``, serial) works through
:func:`open_source`. A truncated file simply ends.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Collection, Iterator, Optional, Tuple

from pymavlink import mavutil

from . import dialect
from .tlog_frames import FastTlogReader

log = logging.getLogger(__name__)

LOG_SUFFIXES = (".tlog", ".bin", ".BIN", ".log")


class LogSource:
    """Iterates the messages of one log file with their receive time."""

    def __init__(self, path: Path, only: Optional[Collection[str]] = None):
        """``only``: the message types the reader needs (a .tlog's others come out as
        :class:`~.tlog_frames.SkippedMessage`, type and receive time only); None = all."""
        self.path = Path(path)
        self.only = only
        if not self.path.exists():
            raise FileNotFoundError(f"{self.path}: no such log")
        self.size_bytes = self.path.stat().st_size
        self.kind = "bin" if self.path.suffix.lower() in (".bin", ".log") else "tlog"
        self.messages_read = 0
        self.read_errors = 0
        #: why the file could not be opened at all (then it reads as empty), else None
        self.open_error: Optional[str] = None
        self._reader: Optional[FastTlogReader] = None
        try:
            self._conn = self._open()
        except Exception as exc:  # noqa: BLE001 - DFReader raises bare Exception on a corrupt FMT
            # DataFlash is indexed at open; a corrupt format record makes the whole file
            # unreadable to pymavlink. Count it and read nothing rather than crash.
            self._conn = None
            self.read_errors = 1
            self.open_error = f"{type(exc).__name__}: {exc}"
            log.error("%s: cannot read this log (%s)", self.path, self.open_error)

    def _open(self):
        if self.kind == "bin":
            return mavutil.mavlink_connection(str(self.path), zero_time_base=True)
        # The streaming reader, not mavlink_connection's mmap one: that pre-scans the
        # whole file at open and raises on corrupt frames (found by tests/test_fuzz_logs.py).
        # Always the project's MAVLink 2 dialect (it parses v1 frames too): with
        # "ardupilotmega" the parser was v1 or v2 depending on what the process had read
        # or sent before (pymavlink switches globally on the first v2 frame), so a corrupt
        # log's frame counts differed between a fresh Dask worker and a used one.
        dialect.use()
        conn = mavutil.mavlogfile(str(self.path), robust_parsing=True)
        conn.post_message = _receive_time_only(conn)
        return conn

    @property
    def bytes_read(self) -> int:
        """How far into the file the reader is (for a progress bar)."""
        conn = self._conn
        if self.kind == "bin":
            return int(getattr(conn, "offset", 0))
        if self._reader is not None:
            return self._reader.bytes_read
        handle = getattr(conn, "filehandle", None) or getattr(conn, "f", None)
        try:
            return handle.tell() if handle is not None else 0
        except (OSError, ValueError):
            return self.size_bytes

    def __iter__(self) -> Iterator[Tuple[object, float]]:
        conn = self._conn
        if conn is None:
            return
        if self.kind == "tlog":
            # the clean records by the fast reader, anything else by pymavlink (issue 15)
            messages = self._reader = FastTlogReader(conn, dialect.mavlink, conn.post_message,
                                                     self._read_error, self.only)
        else:
            messages = self._recv_all(conn)
        for msg in messages:
            self.messages_read += 1
            stamp = getattr(msg, "_timestamp", None)
            log_time = float(stamp) if stamp is not None and math.isfinite(stamp) else float("nan")
            yield msg, log_time

    def _recv_all(self, conn) -> Iterator[object]:
        while True:
            try:
                msg = conn.recv_msg()
            except Exception as exc:  # noqa: BLE001 - third-party parser on untrusted bytes
                if self._read_error(exc):
                    continue
                return
            if msg is None:
                return
            yield msg

    def _read_error(self, exc: Exception) -> bool:
        """Count a read error; False once there are too many to go on."""
        # pymavlink can raise on a frame cut off at the end of the file or on
        # garbage it half-recognises; count it and carry on from there.
        self.read_errors += 1
        if self.read_errors == 1:
            log.warning("%s: read error %s (further ones counted)", self.path, exc)
        if self.read_errors > 10_000:
            log.error("%s: too many read errors, stopping", self.path)
            return False
        return True

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
        if self._conn is None:
            return
        try:
            self._conn.close()
        except Exception:  # pragma: no cover - closing a file never matters
            pass


def _receive_time_only(conn):
    """A ``post_message`` for a tlog reader that does only what a log replay needs.

    pymavlink's own stamps the receive time and then keeps a link state per system
    (latest message of every type, copied per instance; sequence-loss counters;
    flight mode), a third of the read time on these logs and never read here. This
    keeps what ``mavlogfile.post_message`` does for the stream itself: the frame's
    receive time in ``_timestamp``, its link id, and the last good time stamp that
    ``pre_message`` uses to resynchronise after a corrupt frame."""
    def post_message(msg) -> None:
        msg._timestamp = conn._timestamp
        conn.timestamp = msg._timestamp
        conn._last_message = msg
        if msg.get_type() != "BAD_DATA":
            conn._last_timestamp = msg._timestamp
        msg._link = conn._link
    return post_message


def open_log(path, only: Optional[Collection[str]] = None) -> LogSource:
    return LogSource(Path(path), only)


def is_log_file(path: Path) -> bool:
    return path.is_file() and path.suffix in LOG_SUFFIXES and not path.name.endswith(".truth.csv")
