"""Where and how ``companion dashboard --web`` serves: ``--listen HOST:PORT`` and the
access token (``--token`` or ``$COMPANION_DASHBOARD_TOKEN``). No web framework here,
so a bad option is reported even where the ``web`` extra is not installed."""

from __future__ import annotations

import ipaddress
import os
from dataclasses import dataclass
from typing import Optional

TOKEN_ENV = "COMPANION_DASHBOARD_TOKEN"


@dataclass(frozen=True)
class WebOptions:
    """Address to bind and the token every data request must carry (None = open)."""

    host: str
    port: int
    token: Optional[str] = None

    @classmethod
    def from_args(cls, listen: str, token: Optional[str]) -> "WebOptions":
        host, sep, port = listen.rpartition(":")
        host = host.strip("[]")  # [::1]:8080
        if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
            raise ValueError(f"--listen must be HOST:PORT (e.g. 127.0.0.1:8080), got {listen!r}")
        token = token if token is not None else os.environ.get(TOKEN_ENV) or None
        if token is not None and not token.strip():
            raise ValueError("--token must not be empty")
        return cls(host, int(port), token)

    @property
    def loopback(self) -> bool:
        """Bound to this machine only (127.0.0.0/8, ::1 or ``localhost``)."""
        if self.host == "localhost":
            return True
        try:
            return ipaddress.ip_address(self.host).is_loopback
        except ValueError:
            return False  # a host name: it may resolve to anything

    def startup_notes(self) -> list:
        """What an operator must be told before the page is reachable."""
        notes = []
        if not self.loopback:
            notes.append(f"listening on {self.host}:{self.port}, which is NOT loopback: "
                         "other machines can reach this page")
            if self.token is None:
                notes.append(f"no access token: anyone who reaches it sees the fleet "
                             f"(set --token or ${TOKEN_ENV})")
        if self.token is not None:
            notes.append("access token required: header 'Authorization: Bearer TOKEN' "
                         "or '?token=TOKEN' in the URL")
        return notes
