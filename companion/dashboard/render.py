"""The fleet table (rich): one row per vehicle, one column per sensor, recent events.

Degrees only here, at the edge; the payloads carry radians. Rows are worst first
(:func:`~.model.severity`). Roll/pitch/heading are blanked ("–") whenever the
attitude is not current (vehicle stale or offline, autopilot link lost, attitude
older than ``--stale-s``): a number on screen is always a live one.
"""

from __future__ import annotations

from rich.console import Group
from rich.table import Table
from rich.text import Text

from ..health_types import SENSORS
from .model import FleetState, attitude_current, vehicle_status, worst_first

#: state -> (cell text, style); unknown states are shown verbatim
STATE_CELL = {
    "ok": ("ok", "green"),
    "recovering": ("recov", "cyan"),
    "suspect": ("SUSP", "bold yellow"),
    "failed": ("FAIL", "bold red"),
    "unknown": ("?", "dim"),  # no data from that sensor yet
    "absent": ("abs", "bright_black"),  # the vehicle has no such sensor
}

__all__ = ["render", "vehicle_status", "STATE_CELL"]


def render(state: FleetState, now_s: float, stale_after_s: float = 3.0,
           max_events: int = 8) -> Group:
    table = Table(title="companion fleet health", title_justify="left", expand=False)
    table.add_column("sys", justify="right")
    table.add_column("status")
    table.add_column("link")
    table.add_column("roll°", justify="right")
    table.add_column("pitch°", justify="right")
    table.add_column("hdg°", justify="right")
    table.add_column("att. source")
    sensors = list(SENSORS) + sorted({n for v in state.vehicles.values() for n in v.sensors}
                                     - set(SENSORS))
    for name in sensors:
        table.add_column(name)
    for sysid in worst_first(state, now_s, stale_after_s):
        v = state.vehicles[sysid]
        status = vehicle_status(state, v, now_s, stale_after_s)
        style = {"live": "green", "stale": "yellow", "offline": "red"}[status]
        age = "" if v.last_health_s is None else f" {now_s - v.last_health_s:.0f}s"
        connected = v.link.get("connected")
        link = "–" if connected is None else ("up" if connected else "LOST")
        old = status != "live"
        att = v.attitude_deg if attitude_current(state, v, now_s, stale_after_s) else None
        cells = [Text(str(sysid)), Text(status + (age if old else ""), style=style),
                 Text(link, style="dim" if old else ("bold red" if connected is False else "")),
                 *(_angle(att[i] if att else None) for i in range(3)),
                 _sources(v.attitude_sources if att else {})]
        for name in sensors:
            s = v.sensors.get(name)
            if s is None:
                cells.append(Text("–", style="dim"))
            else:
                text, st = STATE_CELL.get(s.state, (s.state, ""))
                cells.append(Text(text, style="dim" if old else st))
        table.add_row(*cells)
    events = sorted(((e, v.sysid) for v in state.vehicles.values() for e in v.events),
                    key=lambda ev: ev[0]["received_s"])[-max_events:]
    parts = [table]
    if events:
        ev = Table(title="recent health transitions", title_justify="left", show_header=True)
        for col in ("sys", "t_boot s", "sensor", "state", "reason"):
            ev.add_column(col)
        for e, sysid in reversed(events):
            text, st = STATE_CELL.get(e["state"], (e["state"], ""))
            tb = e["time_boot_s"]
            ev.add_row(str(sysid), "" if tb is None else f"{tb:.1f}", e["sensor"],
                       Text(text, style=st), e["reason"])
        parts.append(ev)
    if not state.vehicles:
        parts.append(Text("no vehicle seen yet", style="dim"))
    if state.rejected:
        total = sum(state.rejected.values())
        parts.append(Text(f"rejected payloads: {total} ("
                          + ", ".join(f"{k}: {n}" for k, n in state.rejected.most_common(3))
                          + ")", style="yellow"))
    return Group(*parts)


def _angle(x) -> Text:
    return Text("–" if x is None else f"{x:.1f}")


def _sources(sources: dict) -> Text:
    """One name when roll, pitch and heading share a provider, else r:/p:/h: each."""
    if not sources:
        return Text("–", style="dim")
    names = [sources.get(axis, "?") for axis in ("roll", "pitch", "heading")]
    text = names[0] if len(set(names)) == 1 else " ".join(
        f"{axis[0]}:{name}" for axis, name in zip(("roll", "pitch", "heading"), names))
    return Text(text, style="" if set(names) == {"ahrs"} else "yellow")
