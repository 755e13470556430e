"""Fleet health as a dashboard sees it: the latest Zenoh payloads per vehicle.

Pure: payloads (already decoded JSON, or the raw text) and the caller's clock in,
state out. Nothing here trusts a payload: a non-JSON text, a wrong ``schema``, a
missing ``sysid`` or a field of the wrong type is counted in ``rejected`` (by
reason) and logged once per reason, never raised.
"""

from __future__ import annotations

import json
import logging
import math
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Deque, Dict, Mapping, Optional

log = logging.getLogger(__name__)

SCHEMA = 1
#: health states in the order a dashboard sorts them (worst last)
STATES = ("ok", "recovering", "suspect", "failed")


@dataclass
class SensorView:
    state: str
    confidence: Optional[float]
    reason: str


@dataclass
class VehicleView:
    sysid: int
    alive: Optional[bool] = None  # liveliness token: None = never seen either way
    last_health_s: Optional[float] = None  # caller's clock when health last arrived
    time_boot_s: Optional[float] = None
    bitmask: Optional[int] = None
    link: Dict[str, object] = field(default_factory=dict)
    sensors: Dict[str, SensorView] = field(default_factory=dict)
    attitude_deg: Optional[tuple] = None  # roll, pitch, heading (heading may be None)
    last_attitude_s: Optional[float] = None
    events: Deque[dict] = field(default_factory=lambda: deque(maxlen=20))

    def worst_state(self) -> Optional[str]:
        states = [s.state for s in self.sensors.values() if s.state in STATES]
        return max(states, key=STATES.index) if states else None


class FleetState:
    """Vehicles by system id, fed with the service's ``companion/<sysid>/*`` payloads."""

    def __init__(self, max_events: int = 20) -> None:
        self.vehicles: Dict[int, VehicleView] = {}
        self.rejected: Counter = Counter()
        self.received: Counter = Counter()
        self._max_events = max_events

    # ----------------------------------------------------------------- inputs
    def on_payload(self, topic: str, payload, now_s: float) -> bool:
        """One payload of ``topic`` (attitude, health, events; others ignored).
        Returns False (and counts why) when it is rejected."""
        data = self._decode(payload)
        if data is None:
            return False
        handler = {"health": self._health, "attitude": self._attitude,
                   "events": self._event}.get(topic)
        if handler is None:
            return True  # a topic the dashboard does not show (estimates)
        try:
            handler(self._vehicle(data["sysid"]), data, now_s)
        except (KeyError, TypeError, ValueError) as exc:
            self._reject(f"{topic}: bad field ({exc.__class__.__name__}: {exc})")
            return False
        self.received[topic] += 1
        return True

    def on_alive(self, sysid: int, present: bool) -> None:
        """The vehicle's liveliness token appeared (True) or went away (False)."""
        self._vehicle(sysid).alive = bool(present)

    # ---------------------------------------------------------------- queries
    def is_stale(self, vehicle: VehicleView, now_s: float, stale_after_s: float) -> bool:
        """No health for ``stale_after_s`` (the service publishes it at least at
        ``health_rate_hz``), or the liveliness token is gone."""
        if vehicle.alive is False:
            return True
        return vehicle.last_health_s is None or now_s - vehicle.last_health_s > stale_after_s

    # --------------------------------------------------------------- handlers
    def _health(self, v: VehicleView, d: Mapping, now_s: float) -> None:
        sensors = d.get("sensors")
        if not isinstance(sensors, Mapping):
            raise TypeError("sensors is not an object")
        parsed = {}
        for name, s in sensors.items():
            if not isinstance(s, Mapping) or not isinstance(s.get("state"), str):
                raise TypeError(f"sensor {name!r} has no state")
            conf = s.get("confidence")
            parsed[str(name)] = SensorView(
                state=s["state"],
                confidence=float(conf) if isinstance(conf, (int, float)) else None,
                reason=str(s.get("reason") or ""))
        bitmask = d.get("bitmask")
        v.sensors = parsed
        v.bitmask = int(bitmask) if isinstance(bitmask, int) else None
        v.link = dict(d["link"]) if isinstance(d.get("link"), Mapping) else {}
        v.time_boot_s = _number(d.get("time_boot_s"))
        v.last_health_s = now_s
        if v.alive is None:
            v.alive = True  # publishing: alive until the token says otherwise

    def _attitude(self, v: VehicleView, d: Mapping, now_s: float) -> None:
        roll, pitch = _number(d["roll_rad"]), _number(d["pitch_rad"])
        if roll is None or pitch is None:
            raise ValueError("roll/pitch not numbers")
        heading = _number(d.get("heading_rad"))
        v.attitude_deg = (math.degrees(roll), math.degrees(pitch),
                          None if heading is None else math.degrees(heading) % 360.0)
        v.last_attitude_s = now_s

    def _event(self, v: VehicleView, d: Mapping, now_s: float) -> None:
        v.events.append({"time_boot_s": _number(d.get("time_boot_s")),
                         "sensor": str(d["sensor"]), "state": str(d["state"]),
                         "reason": str(d.get("reason") or ""), "received_s": now_s})

    # ---------------------------------------------------------------- helpers
    def _decode(self, payload) -> Optional[dict]:
        if isinstance(payload, (bytes, bytearray)):
            try:
                payload = payload.decode("utf-8")
            except UnicodeDecodeError:
                self._reject("not UTF-8")
                return None
        if isinstance(payload, str):
            try:
                payload = json.loads(payload)
            except ValueError:
                self._reject("not JSON")
                return None
        if not isinstance(payload, dict):
            self._reject("not a JSON object")
            return None
        if payload.get("schema") != SCHEMA:
            self._reject(f"schema {payload.get('schema')!r} (expected {SCHEMA})")
            return None
        sysid = payload.get("sysid")
        if not isinstance(sysid, int) or isinstance(sysid, bool) or not 0 <= sysid <= 255:
            self._reject("sysid missing or not 0-255")
            return None
        return payload

    def _vehicle(self, sysid: int) -> VehicleView:
        v = self.vehicles.get(sysid)
        if v is None:
            v = self.vehicles[sysid] = VehicleView(sysid, events=deque(maxlen=self._max_events))
        return v

    def _reject(self, reason: str) -> None:
        if reason not in self.rejected:
            log.warning("dashboard: rejected a payload: %s (counted from now on)", reason)
        self.rejected[reason] += 1


def _number(x) -> Optional[float]:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    x = float(x)
    return x if math.isfinite(x) else None
