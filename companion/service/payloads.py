"""What the service publishes, built from a :class:`~companion.core.Snapshot` and the
channel registry only, so a new estimator's channels appear everywhere with no new
plumbing. Pure: no sockets, no clocks (rate limiting takes the caller's time).

Public formats (docs/service.md):

* **Health bitmask** (COMPANION_SNAPSHOT ``health_bitmask``, Zenoh ``bitmask``): the one
  encoding of :mod:`companion.health.bitmask`, two bits per sensor ``SENSORS[i]`` (imu,
  accel, gyro, mag, gps, airspeed, baro, ahrs) at bits 2i, 2i+1: 0 ok/unknown,
  1 suspect, 2 failed, 3 recovering.
* **NAMED_VALUE_FLOAT**: one per channel that has a ``short`` name, value in the
  channel's SI unit (radians, m/s …), sent only while available (never stale).
  Bit-mask channels (``*_mask``, e.g. the health monitor's ``hlth_fail``) go as
  NAMED_VALUE_INT instead.
* **Zenoh JSON**: every payload has ``"schema": SCHEMA_VERSION`` and ``"sysid"``.
"""

from __future__ import annotations

import math
import zlib
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

from ..channels import ChannelRegistry
from ..core import Snapshot
from ..health.bitmask import encode as encode_bitmask
from ..health_types import SENSORS, HealthEvent, HealthState, SensorHealth

#: version of every Zenoh JSON payload; bumped on any incompatible change
SCHEMA_VERSION = 1
VALUES_PER_SNAPSHOT_MESSAGE = 40
SENSOR_SLOTS = 8

#: HealthState -> COMPANION_SENSOR_STATE (dialect enum)
STATE_CODE = {HealthState.UNKNOWN: 0, HealthState.OK: 1, HealthState.SUSPECT: 2,
              HealthState.FAILED: 3, HealthState.RECOVERING: 4,
              HealthState.ABSENT: 5}  # COMPANION_SENSOR_STATE_ABSENT (issue 14)

# MAV_STATE values used in our HEARTBEAT
MAV_STATE_BOOT = 1
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5

# MAV_SEVERITY of STATUSTEXT per new health state
SEVERITY = {"failed": 3, "suspect": 4, "recovering": 5, "ok": 6, "unknown": 6,  # ERROR..INFO
            "absent": 6, "low_rate": 5}

NAMED_HEALTH = "health"  # NAMED_VALUE_INT carrying the bitmask


def health_bitmask(health: Mapping[str, SensorHealth]) -> int:
    """The same packed value as the ``health_bitmask`` channel (one definition)."""
    return encode_bitmask(health)["health_bitmask"]


def system_status(health: Optional[Mapping[str, SensorHealth]], link_ok: bool) -> int:
    """MAV_STATE for our HEARTBEAT: BOOT before any output, STANDBY while the
    autopilot link is lost, CRITICAL while a sensor is failed, else ACTIVE."""
    if health is None:
        return MAV_STATE_BOOT
    if not link_ok:
        return MAV_STATE_STANDBY
    if any(v.state == HealthState.FAILED for v in health.values()):
        return MAV_STATE_CRITICAL
    return MAV_STATE_ACTIVE


def virtual_attitude(snap: Snapshot) -> Optional[Tuple[float, float, Optional[float]]]:
    """(roll, pitch, heading-or-None) of the virtual attitude, or None without roll/pitch."""
    roll, pitch = snap.values.get("roll"), snap.values.get("pitch")
    if roll is None or pitch is None:
        return None
    return roll, pitch, snap.values.get("heading")


def is_integer_channel(channel) -> bool:
    """Bit masks (dimensionless channels named ``*_mask``) travel as NAMED_VALUE_INT."""
    return channel.unit == "1" and channel.name.endswith("_mask")


def named_values(registry: ChannelRegistry, snap: Snapshot) -> List[Tuple[str, float, bool]]:
    """(MAVLink name, SI value, as-int) of every available channel with a short name.

    If no channel is a bit mask, the service's own health bitmask is added as the
    NAMED_VALUE_INT ``health`` so the MAVLink side always carries one."""
    out = []
    masks = False
    for channel in registry:
        value = snap.values.get(channel.name)
        as_int = is_integer_channel(channel)
        masks |= as_int
        if channel.short and value is not None:
            out.append((channel.short, value, as_int))
    if not masks:
        out.append((NAMED_HEALTH, health_bitmask(snap.health), True))
    return out


def layout_crc(registry: ChannelRegistry) -> int:
    return zlib.crc32("\n".join(c.name for c in registry).encode("utf-8")) & 0xFFFFFFFF


def snapshot_pages(registry: ChannelRegistry, snap: Snapshot) -> List[dict]:
    """Keyword arguments of COMPANION_SNAPSHOT messages for one snapshot."""
    names = [c.name for c in registry]
    crc = layout_crc(registry)
    mask = health_bitmask(snap.health)
    states = [STATE_CODE.get(snap.health[s].state, 0) if s in snap.health else 0 for s in SENSORS]
    conf = [_percent(snap.health[s].confidence) if s in snap.health else 0 for s in SENSORS]
    states += [0] * (SENSOR_SLOTS - len(states))
    conf += [0] * (SENSOR_SLOTS - len(conf))
    n = VALUES_PER_SNAPSHOT_MESSAGE
    page_count = max(1, math.ceil(len(names) / n))
    pages = []
    for page in range(page_count):
        chunk = names[page * n:(page + 1) * n]
        values = [_nan_if_none(snap.values.get(name)) for name in chunk]
        values += [math.nan] * (n - len(values))
        pages.append({"time_boot_ms": time_boot_ms(snap.time_s), "layout_crc": crc,
                      "health_bitmask": mask, "first_channel": page * n, "page": page,
                      "page_count": page_count, "count": len(chunk),
                      "sensor_state": states[:SENSOR_SLOTS], "sensor_confidence": conf[:SENSOR_SLOTS],
                      "values": values})
    return pages


def statustext(event: HealthEvent, prefix: str) -> Tuple[int, str]:
    """(MAV_SEVERITY, text <= 50 chars) for one health transition."""
    text = f"{prefix} {event.sensor} {event.state}"
    if event.reason:
        text += f": {event.reason}"
    return SEVERITY.get(event.state, 6), text[:50]


def time_boot_ms(time_s: float) -> int:
    """Snapshot time (autopilot clock, s) as a uint32 time_boot_ms."""
    return int(round(time_s * 1000.0)) & 0xFFFFFFFF


# -- Zenoh JSON ----------------------------------------------------------------
def _header(sysid: int, snap: Optional[Snapshot]) -> dict:
    out = {"schema": SCHEMA_VERSION, "sysid": sysid}
    if snap is not None:
        out["time_boot_s"] = round(snap.time_s, 6)
    return out


def attitude_json(sysid: int, snap: Snapshot, rates: Sequence[float]) -> Optional[dict]:
    att = virtual_attitude(snap)
    if att is None:
        return None
    roll, pitch, heading = att
    out = _header(sysid, snap)
    out.update(roll_rad=roll, pitch_rad=pitch, heading_rad=heading,
               rates_rad_s=[_none_if_nan(r) for r in rates],
               sources={k: v for k, v in snap.labels.items() if k.endswith("_source")})
    return out


def estimates_json(sysid: int, snap: Snapshot) -> dict:
    out = _header(sysid, snap)
    out.update(values=dict(snap.values), labels=dict(snap.labels))
    return out


def health_json(sysid: int, health: Mapping[str, SensorHealth], snap: Optional[Snapshot],
                link: Mapping[str, object]) -> dict:
    out = _header(sysid, snap)
    out.update(bitmask=health_bitmask(health), link=dict(link),
               sensors={s: _sensor_json(h) for s, h in health.items()})
    return out


def event_json(sysid: int, event: HealthEvent) -> dict:
    out = {"schema": SCHEMA_VERSION, "sysid": sysid}
    out.update(event.to_json())
    return out


def channels_json(registry: ChannelRegistry) -> List[dict]:
    return [{"index": i, "name": c.name, "unit": c.unit, "description": c.description,
             "reference": c.reference, "mavlink_name": c.short}
            for i, c in enumerate(registry)]


def _sensor_json(h: SensorHealth) -> Dict[str, object]:
    return {"state": h.state.value, "confidence": round(float(h.confidence), 4),
            "flags": list(h.flags), "reason": h.reason}


def _percent(x: float) -> int:
    try:
        return max(0, min(100, int(round(100.0 * float(x)))))
    except (TypeError, ValueError):
        return 0


def _nan_if_none(v: Optional[float]) -> float:
    return math.nan if v is None else float(v)


def _none_if_nan(v) -> Optional[float]:
    return None if v is None or not math.isfinite(v) else float(v)


class RateLimiter:
    """Lets one event through per ``1/rate_hz`` of the caller's clock (no drift build-up)."""

    def __init__(self, rate_hz: float):
        self.period = 1.0 / rate_hz
        self._next: Optional[float] = None
        self._last: Optional[float] = None
        #: smoothed interval between the caller's events (its own rate)
        self._interval: Optional[float] = None

    def reset(self) -> None:
        self._next = None

    def ready(self, now: float) -> bool:
        if self._next is not None and now < self._next - 2.0 * self.period:
            self._next = None  # the clock went back (a new autopilot boot): start over
        self._track_interval(now)
        # an event may come up to half of the caller's own interval early (at most
        # half a period), like the core's slot clocks: a stream at the target rate
        # whose epochs jitter (±30 % on a real link) keeps every epoch, a faster one
        # is thinned to one per slot, and the slots advance by one period, so the
        # rate never exceeds rate_hz
        slack = 0.5 * min(self.period, self._interval or self.period)
        if self._next is None or now >= self._next - slack:
            # schedule from the previous slot, but never fall more than a period behind
            base = now if self._next is None or now - self._next > self.period else self._next
            self._next = base + self.period
            return True
        return False

    def _track_interval(self, now: float) -> None:
        last, self._last = self._last, now
        if last is None or not 0.0 < now - last < 10.0 * self.period:
            return
        gap = now - last
        self._interval = gap if self._interval is None else self._interval + 0.1 * (gap - self._interval)
