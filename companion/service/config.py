"""Config sections of the live service: ``[service]`` (MAVLink side) and ``[zenoh]``.

Both are frozen dataclasses registered in :data:`companion.config.SECTIONS`; every
default below is the documented one (docs/service.md). An impossible value is a
``ValueError`` naming the key, which the loader turns into a ``ConfigError``.
No imports beyond the standard library: ``companion.config`` imports this module.
"""

from __future__ import annotations

from dataclasses import dataclass


def _check(ok: bool, key: str, message: str) -> None:
    if not ok:
        raise ValueError(f"{key}: {message}")


#: Zenoh link protocols whose endpoint address is HOST:PORT
_HOST_PORT_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")
#: every link protocol Zenoh knows (zenoh-link's ALL_SUPPORTED_LINKS; this build may
#: lack some, which then fail at run time like a busy port would not: see zenoh_feed)
ZENOH_PROTOCOLS = _HOST_PORT_PROTOCOLS + ("unixsock-stream", "unixpipe", "serial", "vsock")


def endpoint_problem(endpoint: str) -> str:
    """What is wrong with a Zenoh endpoint such as ``tcp/127.0.0.1:7447`` ('' if
    nothing): no ``PROTOCOL/ADDRESS``, a protocol Zenoh does not know (``tpc``), or a
    HOST:PORT protocol whose port is not an integer in 0..65535. Zenoh's form is
    ``PROTO/ADDRESS[?METADATA][#CONFIG]``. Checked before any session opens, so a value
    that can never work is refused (exit 2) instead of failing at run time."""
    if not isinstance(endpoint, str):
        return f"{endpoint!r} is not a Zenoh endpoint like tcp/127.0.0.1:7447"
    proto, sep, address = endpoint.partition("/")
    if not sep or not proto or not address:
        return f"{endpoint!r} is not a Zenoh endpoint like tcp/127.0.0.1:7447"
    if proto not in ZENOH_PROTOCOLS:
        return (f"{endpoint!r}: unknown Zenoh protocol {proto!r} "
                f"(one of {', '.join(ZENOH_PROTOCOLS)})")
    if proto in _HOST_PORT_PROTOCOLS:
        host, colon, port = address.split("#", 1)[0].split("?", 1)[0].rpartition(":")
        if not colon or not host or not port.isdigit() or int(port) > 65535:
            return f"{endpoint!r}: {proto} needs HOST:PORT with a port in 0..65535"
    return ""


#: values of [service] attitude_output
ATTITUDE_OUTPUT = ("fallback", "always", "never")


@dataclass(frozen=True)
class ServiceConfig:
    """``[service]``: identity, rates and link behaviour of ``companion run``."""

    #: our MAVLink system id; 0 = the autopilot's own (the usual companion setup)
    system_id: int = 0
    #: our component id (191 = MAV_COMP_ID_ONBOARD_COMPUTER)
    component_id: int = 191
    #: which vehicle to follow; 0 = the first autopilot heard
    target_system: int = 0
    #: HEARTBEAT rate
    heartbeat_rate_hz: float = 1.0
    #: highest rate of ATTITUDE / ATTITUDE_QUATERNION (one per output epoch up to this)
    attitude_rate_hz: float = 50.0
    #: when we send ATTITUDE / ATTITUDE_QUATERNION: "fallback" = only while the virtual
    #: roll/pitch does not come from the autopilot's AHRS (docs/service.md "ATTITUDE"),
    #: "always", or "never" (the values still go as NAMED_VALUE_FLOAT and snapshots)
    attitude_output: str = "fallback"
    #: rate of the NAMED_VALUE_FLOAT/INT set (one message per channel per cycle)
    named_value_rate_hz: float = 2.0
    #: rate of COMPANION_SNAPSHOT (project dialect)
    snapshot_rate_hz: float = 5.0
    #: ask the autopilot for the streams the pipeline needs
    request_streams: bool = True
    #: requested rate of the IMU messages (RAW_IMU/SCALED_IMU*/HIGHRES_IMU)
    imu_rate_hz: float = 50.0
    #: requested rate of the other messages (attitude, GPS, air data, wind)
    stream_rate_hz: float = 10.0
    #: no message from the autopilot for this long = link lost (inputs stale)
    link_timeout_s: float = 2.0
    #: time-base reorder window used live (replaces [timebase] reorder_window_s);
    #: 0 = release on arrival (no added latency); > 0 is the floor of latency
    reorder_window_s: float = 0.0
    #: MAVLink 2 signing key file ("" = no signing); must be readable by the owner only
    signing_key_file: str = ""
    #: with a key: drop unsigned / wrongly signed incoming frames
    signing_require: bool = True
    #: signing link id of our outgoing frames
    signing_link_id: int = 0
    #: prefix of our STATUSTEXT messages
    statustext_prefix: str = "AR"

    def __post_init__(self) -> None:
        _check(0 <= self.system_id <= 255, "system_id", "must be 0 (autopilot's) or 1..255")
        _check(1 <= self.component_id <= 255, "component_id", "must be 1..255")
        _check(0 <= self.target_system <= 255, "target_system", "must be 0 (any) or 1..255")
        for key in ("heartbeat_rate_hz", "attitude_rate_hz", "named_value_rate_hz",
                    "snapshot_rate_hz", "imu_rate_hz", "stream_rate_hz"):
            value = getattr(self, key)
            _check(0.0 < value <= 1000.0, key, f"must be in (0, 1000] Hz, got {value}")
        _check(self.attitude_output in ATTITUDE_OUTPUT, "attitude_output",
               f"must be one of {', '.join(ATTITUDE_OUTPUT)}, got {self.attitude_output!r}")
        _check(self.link_timeout_s > 0.0, "link_timeout_s", "must be > 0")
        _check(0.0 <= self.reorder_window_s <= 2.0, "reorder_window_s", "must be in [0, 2] s")
        _check(0 <= self.signing_link_id <= 255, "signing_link_id", "must be 0..255")
        _check(len(self.statustext_prefix) <= 10, "statustext_prefix", "at most 10 characters")


@dataclass(frozen=True)
class ZenohSectionConfig:
    """``[zenoh]``: the session and key space of the Zenoh feed."""

    #: publish on Zenoh at all
    enabled: bool = True
    #: Zenoh's own JSON5 configuration (mode, endpoints, TLS, access control);
    #: "" = the built-in localhost-only default below. --zenoh-config overrides it.
    config_file: str = ""
    #: with no config file: peer mode listening here, multicast scouting off
    listen: str = "tcp/127.0.0.1:7447"
    #: first element of every key: <key_prefix>/<sysid>/...
    key_prefix: str = "companion"
    #: highest rate of the attitude and estimates keys
    rate_hz: float = 10.0
    #: the health key is published on every change and at least this often
    health_rate_hz: float = 1.0

    def __post_init__(self) -> None:
        _check(0.0 < self.rate_hz <= 1000.0, "rate_hz", "must be in (0, 1000] Hz")
        _check(0.0 < self.health_rate_hz <= 1000.0, "health_rate_hz", "must be in (0, 1000] Hz")
        _check(bool(self.key_prefix) and not any(c in self.key_prefix for c in "*$?#"),
               "key_prefix", "must be a plain, non-empty key expression")
        _check(not self.listen or not endpoint_problem(self.listen), "listen",
               endpoint_problem(self.listen))
