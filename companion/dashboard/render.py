"""The fleet table (rich): one row per vehicle, one column per sensor, recent events.

Degrees only here, at the edge; the payloads carry radians.
"""

from __future__ import annotations

from rich.console import Group
from rich.table import Table
from rich.text import Text

from ..health_types import SENSORS
from .model import FleetState, VehicleView

#: state -> (cell text, style); unknown states are shown verbatim
STATE_CELL = {
    "ok": ("ok", "green"),
    "recovering": ("recov", "cyan"),
    "suspect": ("SUSP", "bold yellow"),
    "failed": ("FAIL", "bold red"),
    "unknown": ("?", "dim"),  # no data from that sensor yet
}


def vehicle_status(state: FleetState, v: VehicleView, now_s: float, stale_after_s: float) -> str:
    """"offline" (liveliness token gone), "stale" (no health lately) or "live"."""
    if v.alive is False:
        return "offline"
    return "stale" if state.is_stale(v, now_s, stale_after_s) else "live"


def render(state: FleetState, now_s: float, stale_after_s: float = 3.0,
           max_events: int = 8) -> Group:
    table = Table(title="companion fleet health", title_justify="left", expand=False)
    table.add_column("sys", justify="right")
    table.add_column("status")
    table.add_column("link")
    table.add_column("roll°", justify="right")
    table.add_column("pitch°", justify="right")
    table.add_column("hdg°", justify="right")
    sensors = list(SENSORS) + sorted({n for v in state.vehicles.values() for n in v.sensors}
                                     - set(SENSORS))
    for name in sensors:
        table.add_column(name)
    for sysid in sorted(state.vehicles):
        v = state.vehicles[sysid]
        status = vehicle_status(state, v, now_s, stale_after_s)
        style = {"live": "green", "stale": "yellow", "offline": "red"}[status]
        age = "" if v.last_health_s is None else f" {now_s - v.last_health_s:.0f}s"
        connected = v.link.get("connected")
        link = "–" if connected is None else ("up" if connected else "LOST")
        att = v.attitude_deg
        old = status != "live"  # last known values: shown dim
        cells = [Text(str(sysid)), Text(status + (age if old else ""), style=style),
                 Text(link, style="dim" if old else ("red" if connected is False else "")),
                 *(_angle(att[i] if att else None, old) for i in range(3))]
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


def _angle(x, dim: bool = False) -> Text:
    return Text("–" if x is None else f"{x:.1f}", style="dim" if dim else "")
