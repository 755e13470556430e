"""Fleet health as a dashboard sees it: the latest Zenoh payloads per vehicle.

Pure: payloads (already decoded JSON, or the raw text) and the caller's clock in,
state out. Nothing here trusts a payload: a non-JSON text, a wrong ``schema``, a
missing ``sysid`` or a field of the wrong type is counted in ``rejected`` (by
reason) and logged once per reason, never raised.

:func:`fleet_summary` is the one machine-readable view: ``companion dashboard --once
--json`` prints it and the web page's ``GET /api/fleet`` serves it. An attitude is
*current* only while the vehicle is live, its link is not lost and the attitude
itself is younger than ``stale_after_s``; otherwise the top-level angles are
``null`` (the last known ones stay under ``attitude``, marked not current).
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
#: health states in the order a dashboard sorts them (worst last); ``absent`` (a
#: sensor the vehicle does not have) and ``unknown`` (no data yet) rank with ok
STATES = ("ok", "recovering", "suspect", "failed")
#: seconds of roll/pitch trace kept per vehicle (the web page's last minute)
TRACE_S = 60.0


@dataclass
class SensorView:
    """One sensor's last health as a dashboard shows it."""
    state: str
    confidence: Optional[float]
    reason: str


@dataclass
class VehicleView:
    """Everything the dashboards know of one vehicle (health, attitude, link, events, trace)."""
    sysid: int
    alive: Optional[bool] = None  # liveliness token: None = never seen either way
    last_health_s: Optional[float] = None  # caller's clock when health last arrived
    time_boot_s: Optional[float] = None
    bitmask: Optional[int] = None
    link: Dict[str, object] = field(default_factory=dict)
    sensors: Dict[str, SensorView] = field(default_factory=dict)
    attitude_deg: Optional[tuple] = None  # roll, pitch, heading (heading may be None)
    attitude_sources: Dict[str, str] = field(default_factory=dict)  # roll/pitch/heading -> provider
    last_attitude_s: Optional[float] = None
    events: Deque[dict] = field(default_factory=lambda: deque(maxlen=20))
    #: (received_s, kind, roll_deg, pitch_deg, seq); kind "ahrs" (the published
    #: attitude while it is the autopilot's), "virtual" (published, from another
    #: provider) or "ekf" (the independent EKF from the estimates payload); seq counts
    #: the vehicle's points, so a reader can ask for "what came after N"
    trace: Deque[tuple] = field(default_factory=lambda: deque(maxlen=4000))
    trace_seq: int = 0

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
        #: bumped on every accepted payload or liveliness change (the web pusher's cue)
        self.version = 0

    # ----------------------------------------------------------------- inputs
    def on_payload(self, topic: str, payload, now_s: float) -> bool:
        """One payload of ``topic`` (attitude, health, events; others ignored).
        Returns False (and counts why) when it is rejected."""
        data = self._decode(payload)
        if data is None:
            return False
        handler = {"health": self._health, "attitude": self._attitude,
                   "events": self._event, "estimates": self._estimates}.get(topic)
        if handler is None:
            return True  # a topic the dashboard does not show (estimates)
        try:
            handler(self._vehicle(data["sysid"]), data, now_s)
        except (KeyError, TypeError, ValueError) as exc:
            self._reject(f"{topic}: bad field ({exc.__class__.__name__}: {exc})")
            return False
        self.received[topic] += 1
        self.version += 1
        return True

    def on_alive(self, sysid: int, present: bool) -> None:
        """The vehicle's liveliness token appeared (True) or went away (False)."""
        self._vehicle(sysid).alive = bool(present)
        self.version += 1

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
        sources = d.get("sources")
        # the service's labels are "<axis>_source"; a missing one is shown as unknown
        v.attitude_sources = ({k[:-len("_source")]: str(x) for k, x in sources.items()
                               if isinstance(k, str) and k.endswith("_source")}
                              if isinstance(sources, Mapping) else {})
        v.last_attitude_s = now_s
        kind = "ahrs" if v.attitude_sources.get("roll") == "ahrs" else "virtual"
        self._trace(v, now_s, kind, v.attitude_deg[0], v.attitude_deg[1])

    def _estimates(self, v: VehicleView, d: Mapping, now_s: float) -> None:
        values = d.get("values")
        if not isinstance(values, Mapping):
            raise TypeError("values is not an object")
        roll, pitch = _number(values.get("ekf_roll")), _number(values.get("ekf_pitch"))
        if roll is not None and pitch is not None:
            self._trace(v, now_s, "ekf", math.degrees(roll), math.degrees(pitch))

    @staticmethod
    def _trace(v: VehicleView, now_s: float, kind: str, roll_deg: float, pitch_deg: float) -> None:
        v.trace_seq += 1
        v.trace.append((now_s, kind, roll_deg, pitch_deg, v.trace_seq))
        while v.trace and now_s - v.trace[0][0] > TRACE_S:
            v.trace.popleft()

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


# ----------------------------------------------------------- shared views
def vehicle_status(state: FleetState, v: VehicleView, now_s: float, stale_after_s: float) -> str:
    """"offline" (liveliness token gone), "stale" (no health lately) or "live"."""
    if v.alive is False:
        return "offline"
    return "stale" if state.is_stale(v, now_s, stale_after_s) else "live"


def attitude_current(state: FleetState, v: VehicleView, now_s: float, stale_after_s: float) -> bool:
    """Whether the last attitude may be shown as now: the vehicle live, its autopilot
    link not lost, and the attitude itself younger than ``stale_after_s``."""
    return (v.attitude_deg is not None and v.last_attitude_s is not None
            and vehicle_status(state, v, now_s, stale_after_s) == "live"
            and v.link.get("connected") is not False
            and now_s - v.last_attitude_s <= stale_after_s)


#: rank of what a vehicle needs from a person (higher = worse), for "worst first"
_STATUS_RANK = {"offline": 60, "stale": 50}
_SENSOR_RANK = {"failed": 30, "suspect": 20, "recovering": 10}


def severity(status: str, link_lost: bool, worst_sensor: Optional[str]) -> int:
    """Sort key of a vehicle card/row: offline > stale > link lost > failed > suspect
    > recovering > ok (the maximum of what applies)."""
    return max(_STATUS_RANK.get(status, 0), 40 if link_lost else 0,
               _SENSOR_RANK.get(worst_sensor or "", 0))


def fleet_summary(state: FleetState, now_s: float, stale_after_s: float) -> dict:
    """Machine-readable view of the fleet (``--once --json``, ``GET /api/fleet``),
    degrees at the edge; ``order`` lists the system ids worst first."""
    vehicles = {}
    for sysid, v in sorted(state.vehicles.items()):
        status = vehicle_status(state, v, now_s, stale_after_s)
        current = attitude_current(state, v, now_s, stale_after_s)
        att = v.attitude_deg
        link_lost = v.link.get("connected") is False
        worst = v.worst_state()
        vehicles[str(sysid)] = {
            "status": status,
            "health_age_s": _age(now_s, v.last_health_s),
            "time_boot_s": v.time_boot_s, "bitmask": v.bitmask, "link": v.link,
            "roll_deg": att[0] if current else None, "pitch_deg": att[1] if current else None,
            "heading_deg": att[2] if current else None,
            "attitude": {"current": current, "age_s": _age(now_s, v.last_attitude_s),
                         "roll_deg": att[0] if att else None, "pitch_deg": att[1] if att else None,
                         "heading_deg": att[2] if att else None,
                         "sources": dict(v.attitude_sources)},
            "sensors": {n: {"state": s.state, "confidence": s.confidence, "reason": s.reason}
                        for n, s in v.sensors.items()},
            "worst_sensor": worst,
            "severity": severity(status, link_lost, worst),
            "events": [{"time_boot_s": e["time_boot_s"], "sensor": e["sensor"], "state": e["state"],
                        "reason": e["reason"], "age_s": _age(now_s, e["received_s"])}
                       for e in v.events]}
    order = sorted(vehicles, key=lambda k: (-vehicles[k]["severity"], int(k)))
    return {"vehicles": vehicles, "order": order, "rejected": dict(state.rejected)}


def worst_first(state: FleetState, now_s: float, stale_after_s: float) -> list:
    """System ids ordered by :func:`severity`, worst first (ties by id)."""
    def key(sysid):
        v = state.vehicles[sysid]
        status = vehicle_status(state, v, now_s, stale_after_s)
        return -severity(status, v.link.get("connected") is False, v.worst_state()), sysid
    return sorted(state.vehicles, key=key)


def needs_attention(summary: dict) -> bool:
    """True when a person should look: nothing seen, a vehicle not live, its
    autopilot link lost, or a sensor failed."""
    vehicles = summary["vehicles"].values()
    if not vehicles:
        return True
    return any(v["status"] != "live" or v["link"].get("connected") is False
               or any(s["state"] == "failed" for s in v["sensors"].values())
               for v in vehicles)


def trace_points(state: FleetState, since: Optional[Mapping[int, int]] = None) -> Dict[str, list]:
    """Trace points after sequence number ``since[sysid]`` (all kept ones where it has
    none, or for ``since=None``), per system id, as ``[received_s, kind, roll_deg,
    pitch_deg, seq]`` rounded for the wire."""
    out = {}
    for sysid, v in state.vehicles.items():
        after = (since or {}).get(sysid, 0)
        pts = []
        for t, k, r, p, seq in reversed(v.trace):  # newest first: stop at the cursor
            if seq <= after:
                break
            pts.append([round(t, 3), k, round(r, 2), round(p, 2), seq])
        if pts:
            out[str(sysid)] = pts[::-1]
    return out


def _age(now_s: float, then_s: Optional[float]) -> Optional[float]:
    return None if then_s is None else round(now_s - then_s, 3)


def _number(x) -> Optional[float]:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    x = float(x)
    return x if math.isfinite(x) else None
