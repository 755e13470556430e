"""``companion dashboard``: live fleet health from the services' Zenoh feeds.

    companion dashboard [--connect ENDPOINT]... [--zenoh-config FILE]
                        [--prefix companion] [--stale-s 3]
                        [--once [--wait S] [--json]]
                        [--web [--listen HOST:PORT] [--token TOKEN]]

Live (default): a table refreshed twice a second until Ctrl-C. ``--once``: listen
for ``--wait`` seconds, print the table (or ``--json``) once and exit with 0 when
every vehicle seen is live, its autopilot link up and no sensor failed, 1 otherwise
(including "no vehicle seen") — for scripts and monitoring. ``--web``: the same
feed as a live web page (:mod:`.web`, docs/dashboard.md).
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
                   help="a vehicle with no health message for this long is 'stale'; "
                        "an attitude older than this is not shown")
    p.add_argument("--once", action="store_true", help="print once and exit (exit code 1 = attention)")
    p.add_argument("--wait", type=float, default=3.0, help="with --once: listen this long, s")
    p.add_argument("--json", action="store_true", help="with --once: JSON instead of a table")
    p.add_argument("--web", action="store_true",
                   help="serve the live web page (and GET /api/fleet) instead of the table")
    p.add_argument("--listen", default="127.0.0.1:8080", metavar="HOST:PORT",
                   help="with --web: address to serve on (default loopback 127.0.0.1:8080)")
    p.add_argument("--token", default=None,
                   help="with --web: access token required of every request (default: "
                        "$COMPANION_DASHBOARD_TOKEN; none = open)")


def _option_problem(args) -> str:
    """A value that can never work ('' if none): exit 2 instead of "no vehicle seen"."""
    import math

    from ..service.config import endpoint_problem

    if not (math.isfinite(args.stale_s) and args.stale_s > 0) or \
            not (math.isfinite(args.wait) and args.wait >= 0):
        return "--stale-s must be a finite number > 0 and --wait >= 0"
    for endpoint in args.connect or ():
        problem = endpoint_problem(endpoint)
        if problem:
            return f"cannot open the Zenoh session: --connect {problem}"
    return ""


def main(args) -> int:
    problem = _option_problem(args)
    if problem:
        print(f"companion dashboard: {problem}", file=sys.stderr)
        return 2
    if args.web and args.once:
        print("companion dashboard: --web and --once exclude each other", file=sys.stderr)
        return 2
    web_options = None
    if args.web:
        from .web_options import WebOptions

        try:
            web_options = WebOptions.from_args(args.listen, args.token)
        except ValueError as exc:
            print(f"companion dashboard: {exc}", file=sys.stderr)
            return 2
    from rich.console import Console

    from .feed import WEB_TOPICS, FleetSubscriber, dashboard_config
    from .model import fleet_summary, needs_attention
    from .render import render

    try:
        conf = dashboard_config(args.zenoh_config, args.connect or ["tcp/127.0.0.1:7447"])
        sub = FleetSubscriber(conf, prefix=args.prefix,
                              **({"topics": WEB_TOPICS} if args.web else {}))
    except Exception as exc:  # zenoh raises its own ZError for a bad config/endpoint
        print(f"companion dashboard: cannot open the Zenoh session: {exc}", file=sys.stderr)
        return 2
    if web_options is not None:
        try:
            from .web import serve
        except ImportError as exc:  # the optional [web] extra is not installed
            sub.close()
            print(f"companion dashboard --web needs the 'web' extra "
                  f"(pip install 'companion-ar[web]'): {exc}", file=sys.stderr)
            return 2
        try:
            return serve(sub, web_options, args.stale_s)
        finally:
            sub.close()
    console = Console()
    if not console.is_terminal:
        console = Console(width=200)  # piped or logged: do not squeeze the columns to 80
    try:
        if args.once:
            time.sleep(args.wait)
            with sub.lock:
                now = sub.clock()
                view = fleet_summary(sub.state, now, args.stale_s)
                if args.json:
                    print(json.dumps(view, indent=1))
                else:
                    console.print(render(sub.state, now, args.stale_s))
            return 1 if needs_attention(view) else 0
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
