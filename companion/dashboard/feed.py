"""Zenoh subscription that feeds a :class:`FleetState` (eclipse-zenoh 1.x).

Subscribes to ``<prefix>/*/{attitude,health,events}`` (the web page: ``estimates``
too) and the liveliness tokens
``<prefix>/*/alive`` (with history, so vehicles already up are seen at once). The
callbacks run on Zenoh's threads; the state is guarded by one lock, and every
callback swallows what it cannot parse (counted by the model) so a bad payload
never ends the subscription.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from typing import Callable, List, Optional, Sequence

from .model import FleetState

log = logging.getLogger(__name__)

TOPICS = ("attitude", "health", "events")
#: the web page also draws the independent EKF's roll/pitch (from ``estimates``)
WEB_TOPICS = TOPICS + ("estimates",)


def dashboard_config(config_file: Optional[str], connect: Sequence[str]):
    """A client-side ``zenoh.Config``: the given JSON5 file, else a peer that connects
    to ``connect`` (the service listens on tcp/127.0.0.1:7447 by default), listens
    nowhere and does not scout."""
    import zenoh

    if config_file:
        return zenoh.Config.from_file(str(config_file))
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


def _sysid_of(key: str, prefix: str) -> Optional[int]:
    """``<prefix>/<sysid>/<topic>`` -> sysid, or None."""
    parts = key.split("/")
    root = prefix.split("/")
    if len(parts) != len(root) + 2 or parts[:len(root)] != root:
        return None
    try:
        return int(parts[len(root)])
    except ValueError:
        return None


class FleetSubscriber:
    """Owns the Zenoh session and keeps ``state`` current; ``clock`` gives the
    dashboard's own time (monotonic seconds) for staleness."""

    def __init__(self, conf, prefix: str = "companion", state: Optional[FleetState] = None,
                 clock: Callable[[], float] = time.monotonic, topics: Sequence[str] = TOPICS):
        import zenoh

        self._zenoh = zenoh
        self.prefix = prefix
        self.state = state or FleetState()
        self.clock = clock
        self.lock = threading.Lock()
        self.session = zenoh.open(conf)
        self._subs: List[object] = [
            self.session.declare_subscriber(f"{prefix}/*/{topic}", self._on_sample)
            for topic in topics]
        self._alive = self.session.liveliness().declare_subscriber(
            f"{prefix}/*/alive", self._on_alive, history=True)

    def _on_sample(self, sample) -> None:
        try:
            key = str(sample.key_expr)
            topic = key.rsplit("/", 1)[-1]
            payload = sample.payload.to_bytes()
            with self.lock:
                self.state.on_payload(topic, payload, self.clock())
        except Exception:  # a callback must never die: count and go on
            with self.lock:
                self.state.rejected["callback error"] += 1
            log.exception("dashboard: sample callback failed")

    def _on_alive(self, sample) -> None:
        sysid = _sysid_of(str(sample.key_expr), self.prefix)
        if sysid is None:
            return
        present = sample.kind == self._zenoh.SampleKind.PUT
        with self.lock:
            self.state.on_alive(sysid, present)

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self._alive.undeclare()
        self.session.close()
