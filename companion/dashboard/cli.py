"""``companion dashboard``: live fleet health from the services' Zenoh feeds.

    companion dashboard [--connect ENDPOINT]... [--zenoh-config FILE]
                        [--prefix companion] [--stale-s 3]
                        [--once [--wait S] [--json]]

Live (default): a table refreshed twice a second until Ctrl-C. ``--once``: listen
for ``--wait`` seconds, print the table (or ``--json``) once and exit with 0 when
every vehicle seen is live and no sensor is failed, 1 otherwise (including "no
vehicle seen") — for scripts and monitoring.
"""

from __future__ import annotations

import json
import signal
import sys
import threading
import time


def add_arguments(p) -> None:
    p.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help="Zenoh endpoint of a service or router (repeatable; "
                        "default tcp/127.0.0.1:7447, the service's default listen)")
    p.add_argument("--zenoh-config", default=None, metavar="FILE",
                   help="Zenoh JSON5 config instead of --connect (TLS, routers, access control)")
    p.add_argument("--prefix", default="companion", help="[zenoh] key_prefix of the services")
    p.add_argument("--stale-s", type=float, default=3.0,
                   help="a vehicle with no health message for this long is 'stale'")
    p.add_argument("--once", action="store_true", help="print once and exit (exit code 1 = attention)")
    p.add_argument("--wait", type=float, default=3.0, help="with --once: listen this long, s")
    p.add_argument("--json", action="store_true", help="with --once: JSON instead of a table")


def summary(state, now_s: float, stale_after_s: float) -> dict:
    """Machine-readable view of the fleet (``--once --json``), degrees at the edge."""
    from .render import vehicle_status

    out = {"vehicles": {}, "rejected": dict(state.rejected)}
    for sysid, v in sorted(state.vehicles.items()):
        att = v.attitude_deg
        out["vehicles"][str(sysid)] = {
            "status": vehicle_status(state, v, now_s, stale_after_s),
            "health_age_s": None if v.last_health_s is None else round(now_s - v.last_health_s, 3),
            "time_boot_s": v.time_boot_s, "bitmask": v.bitmask, "link": v.link,
            "roll_deg": att[0] if att else None, "pitch_deg": att[1] if att else None,
            "heading_deg": att[2] if att else None,
            "sensors": {n: {"state": s.state, "confidence": s.confidence, "reason": s.reason}
                        for n, s in v.sensors.items()},
            "events": list(v.events)}
    return out


def attention(summary_: dict) -> bool:
    """True when a person should look: nothing seen, a vehicle not live, a sensor failed."""
    vehicles = summary_["vehicles"].values()
    if not vehicles:
        return True
    return any(v["status"] != "live" or any(s["state"] == "failed" for s in v["sensors"].values())
               for v in vehicles)


def main(args) -> int:
    if args.stale_s <= 0 or args.wait < 0:
        print("companion dashboard: --stale-s must be > 0 and --wait >= 0", file=sys.stderr)
        return 2
    from rich.console import Console

    from .feed import FleetSubscriber, dashboard_config
    from .render import render

    try:
        conf = dashboard_config(args.zenoh_config, args.connect or ["tcp/127.0.0.1:7447"])
        sub = FleetSubscriber(conf, prefix=args.prefix)
    except Exception as exc:  # zenoh raises its own ZError for a bad config/endpoint
        print(f"companion dashboard: cannot open the Zenoh session: {exc}", file=sys.stderr)
        return 2
    console = Console()
    if not console.is_terminal:
        console = Console(width=200)  # piped or logged: do not squeeze the columns to 80
    try:
        if args.once:
            time.sleep(args.wait)
            with sub.lock:
                now = sub.clock()
                view = summary(sub.state, now, args.stale_s)
                if args.json:
                    print(json.dumps(view, indent=1))
                else:
                    console.print(render(sub.state, now, args.stale_s))
            return 1 if attention(view) else 0
        from rich.live import Live

        stop = threading.Event()
        signal.signal(signal.SIGTERM, lambda *_: stop.set())
        with Live(console=console, refresh_per_second=2, screen=False) as live:
            while not stop.is_set():
                with sub.lock:
                    live.update(render(sub.state, sub.clock(), args.stale_s))
                stop.wait(0.5)
        return 0
    except KeyboardInterrupt:
        return 0
    finally:
        sub.close()
