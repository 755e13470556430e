"""The Zenoh side of the service (eclipse-zenoh 1.x).

Key space (``<prefix>`` = ``[zenoh] key_prefix``, default ``companion``):

=============================  ===============================================
``<prefix>/<sysid>/attitude``  virtual attitude, rate-limited to ``rate_hz``
``<prefix>/<sysid>/estimates`` every channel value (SI) and label
``<prefix>/<sysid>/health``    per-sensor health + bitmask + link state, on
                               every change and at least ``health_rate_hz``
``<prefix>/<sysid>/events``    one message per health transition
``<prefix>/<sysid>/status``    queryable: latest snapshot, channel list, config,
                               counters
``<prefix>/<sysid>/alive``     liveliness token while the service runs
=============================  ===============================================

Payloads are UTF-8 JSON with ``"schema": 1`` (see :mod:`.payloads`), encoding
``application/json`` on every put and on the status reply, which is sent on the
concrete key ``<prefix>/<sysid>/status`` whatever wildcard the query used. The Zenoh
session comes from a Zenoh JSON5 config file when given (its own mode, endpoints,
TLS, access control); otherwise a localhost-only default: peer mode listening on
``[zenoh] listen`` (tcp/127.0.0.1:7447), multicast and gossip scouting off.
"""

from __future__ import annotations

import json
import logging
import math
import re
import threading
from typing import Callable, Optional

log = logging.getLogger(__name__)
#: the encoding of every payload (a Zenoh encoding string, understood by any binding)
JSON = "application/json"


class ZenohConfigError(ValueError):
    """A Zenoh setting that can never work (missing or unparseable config file, a
    malformed endpoint): the command exits 2 naming it. Trouble that may pass (a port
    in use) is not this: the service warns and runs without Zenoh."""


def zenoh_config(config_file: Optional[str], listen: str, where: str = "[zenoh] config_file"):
    """A ``zenoh.Config``: from ``config_file`` if given (``where`` names the setting
    in errors), else the localhost default."""
    import zenoh

    from .config import endpoint_problem

    if config_file:
        try:
            conf = zenoh.Config.from_file(str(config_file))
        except Exception as exc:  # zenoh's ZError: missing file, bad JSON5, unknown keys
            raise ZenohConfigError(f"{where} {config_file!r}: {exc}") from exc
        for key in ("listen/endpoints", "connect/endpoints"):
            for endpoint in _endpoints(conf, key):
                problem = endpoint_problem(endpoint)
                if problem:
                    raise ZenohConfigError(f"{where} {config_file!r}: {key}: {problem}")
        return conf
    problem = endpoint_problem(listen) if listen else ""
    if problem:
        raise ZenohConfigError(f"[zenoh] listen: {problem}")
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("listen/endpoints", json.dumps([listen] if listen else []))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    return conf


def _endpoints(conf, key: str) -> list:
    """The endpoints a config lists under ``key``: a list, or one per mode
    (``{router: [...], peer: [...]}``)."""
    try:
        value = json.loads(conf.get_json(key))
    except Exception:  # not set in this file
        return []
    if isinstance(value, dict):
        return [e for v in value.values() for e in (v if isinstance(v, list) else [v])]
    return value if isinstance(value, list) else [value]


#: session errors that may pass (the service warns and runs without Zenoh): a port in
#: use, an address not up yet (a LAN interface at boot), a router not reachable yet
_PASSING = re.compile(r"os error (98|99|111)\b|Address already in use|Cannot assign requested"
                      r"|Unable to connect|Connection refused")


def session_error_passes(exc: BaseException) -> bool:
    """A failed ``zenoh.open`` that may work later (see ``_PASSING``); anything else
    (an unsupported protocol, a bad TLS file, …) never will: ZenohConfigError."""
    return bool(_PASSING.search(str(exc)))


def dumps(payload) -> str:
    """JSON with NaN/inf as null (JSON has no NaN)."""
    return json.dumps(_clean(payload), separators=(",", ":"), sort_keys=True)


#: types _clean returns as they are (checked by exact type first: the payloads are
#: mostly flat dicts of floats, strings and ints, built 10+ times a second)
_AS_IS = frozenset({str, int, bool, type(None)})


def _clean(value):
    t = type(value)
    if t is float:
        return value if math.isfinite(value) else None
    if t in _AS_IS:
        return value
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {(k if type(k) is str else str(k)): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


class ZenohFeed:
    """Publishers, the status queryable and the liveliness token for one vehicle.

    The session opens at once (so peers can connect while we wait for the
    autopilot); the keys are declared by :meth:`bind` once the system id is known.
    """

    TOPICS = ("attitude", "estimates", "health", "events")

    def __init__(self, conf, prefix: str, status: Callable[[], dict]):
        import zenoh

        self.root = prefix
        self.prefix: Optional[str] = None
        self._status = status
        self._lock = threading.Lock()
        self.session = zenoh.open(conf)
        self.publishers = {}
        self.queryable = None
        self.token = None
        self.published = {t: 0 for t in self.TOPICS}
        self.queries = 0
        self.errors = 0

    def bind(self, sysid: int) -> None:
        with self._lock:
            if self.prefix is not None:
                return
            self.prefix = f"{self.root}/{sysid}"
            self.publishers = {t: self.session.declare_publisher(f"{self.prefix}/{t}",
                                                                 encoding=JSON)
                               for t in self.TOPICS}
            self.queryable = self.session.declare_queryable(f"{self.prefix}/status", self._on_query)
            self.token = self.session.liveliness().declare_token(f"{self.prefix}/alive")
        log.info("zenoh: publishing under %s/*", self.prefix)

    def put(self, topic: str, payload: dict) -> None:
        if topic not in self.publishers:
            return  # not bound yet
        try:
            self.publishers[topic].put(dumps(payload))
            self.published[topic] += 1
        except Exception as exc:  # a Zenoh error must never stop the service
            self.errors += 1
            if self.errors == 1:
                log.warning("zenoh put %s failed: %s (further ones counted)", topic, exc)

    def _on_query(self, query) -> None:
        # Runs on a Zenoh thread; status() only reads references swapped atomically.
        try:
            self.queries += 1
            for attempt in range(3):
                try:
                    status = self._status()
                    break
                except RuntimeError:  # a counter dict changed under us: read again
                    if attempt == 2:
                        raise
            query.reply(f"{self.prefix}/status", dumps(status), encoding=JSON)
        except Exception as exc:
            self.errors += 1
            log.warning("zenoh status query failed: %s", exc)

    def close(self) -> None:
        """Undeclare the token first, so watchers see the service go at once."""
        with self._lock:
            for thing in (self.token, self.queryable, *self.publishers.values()):
                if thing is None:
                    continue
                try:
                    thing.undeclare()
                except Exception:  # pragma: no cover - best effort on shutdown
                    pass
            try:
                self.session.close()
            except Exception:  # pragma: no cover
                pass


def zenoh_factory_from_config(config, zenoh_config_file: Optional[str], status: Callable[[], dict]):
    """A function () -> ZenohFeed (session open, keys bound later), or None when
    Zenoh is disabled. Raises ZenohConfigError for a config file or endpoint that can
    never work (checked here, before the caller opens its MAVLink link)."""
    zc = config.zenoh
    if not zc.enabled:
        return None
    # built now: a setting that can never work raises ZenohConfigError before any
    # link opens; the session itself opens in the Engine (a busy port: warn, go on)
    where = "--zenoh-config" if zenoh_config_file else "[zenoh] config_file"
    conf = zenoh_config(zenoh_config_file or zc.config_file or None, zc.listen, where)
    return lambda: ZenohFeed(conf, zc.key_prefix, status)
