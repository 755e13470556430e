"""The MAVLink 2 signing secret of the live link, read from a file only its owner may read."""

from __future__ import annotations

import os
import stat
from pathlib import Path


class SigningKeyError(ValueError):
    """The signing key file is missing, unreadable, badly formed or too open."""


def load_signing_key(path) -> bytes:
    """The 32-byte secret from ``path`` (64 hex chars, or 32 raw bytes).

    Refuses a file that group or others may read or write: a signing key anyone
    on the companion can read protects nothing.
    """
    path = Path(path)
    try:
        st = path.stat()
        data = path.read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"signing key {path}: cannot read ({exc.strerror})") from exc
    if st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise SigningKeyError(f"signing key {path}: mode {stat.S_IMODE(st.st_mode):04o} lets "
                              f"others read it; chmod 600 it")
    if hasattr(os, "geteuid") and st.st_uid != os.geteuid():
        raise SigningKeyError(f"signing key {path}: owned by uid {st.st_uid}, not by the "
                              f"service user (uid {os.geteuid()})")
    text = data.strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    if len(data) == 32:
        return data
    raise SigningKeyError(f"signing key {path}: expected 64 hex characters or 32 raw bytes, "
                          f"got {len(data)} bytes")
