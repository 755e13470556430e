"""``companion run --mavlink URL [--config FILE] [--zenoh-config FILE] [--source mavsdk]
[--mavlink-out URL]...``

Public interface (docs/service.md). Exit codes: 0 after SIGTERM/SIGINT, 2 for a bad
command line, config or signing key, a malformed URL or a Zenoh setting that can never
work (the message names the key, flag or file).
"""

from __future__ import annotations

import logging
import sys

log = logging.getLogger("companion.service")


def add_arguments(p) -> None:
    p.add_argument("--mavlink", required=True, metavar="URL",
                   help="autopilot link: udpin:0.0.0.0:14550, tcp:HOST:PORT, /dev/ttyAMA0,921600 "
                        "(with --source mavsdk: a MAVSDK URL such as udpin://0.0.0.0:14550)")
    p.add_argument("--config", help="TOML configuration file ([service], [zenoh], … sections)")
    p.add_argument("--zenoh-config", help="Zenoh JSON5 configuration file (overrides [zenoh])")
    p.add_argument("--source", choices=("mavlink", "mavsdk"), default="mavlink",
                   help="input path: pymavlink (default) or MAVSDK-Python telemetry")
    p.add_argument("--mavlink-out", metavar="URL", action="append", default=[],
                   help="also publish our MAVLink messages here, repeatable (a GCS or a "
                        "router's input, e.g. udpout:127.0.0.1:14560); with --source mavsdk "
                        "the only MAVLink output")
    p.add_argument("--inject", action="append", default=[], metavar="SPEC",
                   help="test only: fault injection as in `companion replay` (times from the "
                        "first sample)")


class JournalFormatter(logging.Formatter):
    """``<priority>LEVEL logger: message``: the sd-daemon prefix lets journald keep each
    line's severity (``journalctl -p warning`` works); used when stderr is the journal."""

    PRIORITY = {logging.CRITICAL: 2, logging.ERROR: 3, logging.WARNING: 4, logging.INFO: 6,
                logging.DEBUG: 7}

    def format(self, record) -> str:
        prio = self.PRIORITY.get(record.levelno, 6)
        return "\n".join(f"<{prio}>{line}" for line in super().format(record).splitlines())


def use_journal_format() -> bool:
    """Switch stderr logging to :class:`JournalFormatter` under systemd (JOURNAL_STREAM)."""
    import os

    if not os.environ.get("JOURNAL_STREAM"):
        return False
    fmt = JournalFormatter("%(levelname)s %(name)s: %(message)s")
    for handler in logging.getLogger().handlers:
        handler.setFormatter(fmt)
    return True


def _url_problem(args) -> str:
    """A URL of the wrong family for its option ('' if all fit): a MAVSDK URL given to
    the pymavlink source (or the reverse) would otherwise fail late or be misread."""
    mavsdk_url = "://" in args.mavlink
    if args.source == "mavsdk" and not mavsdk_url:
        return (f"--mavlink {args.mavlink!r}: --source mavsdk takes a MAVSDK URL such as "
                f"udpin://0.0.0.0:14550 or serial:///dev/ttyAMA0:921600")
    if args.source == "mavlink" and mavsdk_url:
        return (f"--mavlink {args.mavlink!r} is a MAVSDK URL: add --source mavsdk, or use "
                f"pymavlink syntax such as udpin:0.0.0.0:14550")
    bad = [u for u in args.mavlink_out if "://" in u]
    if bad:
        return f"--mavlink-out {bad[0]!r}: pymavlink syntax, e.g. udpout:127.0.0.1:14560"
    from mavlink_bridge.connection_url import url_problem

    # a typo can never open: refused now, not retried for ever (a missing device is)
    urls = [("--mavlink-out", u) for u in args.mavlink_out]
    if args.source == "mavlink":
        urls.insert(0, ("--mavlink", args.mavlink))
    for flag, url in urls:
        problem = url_problem(url)
        if problem:
            return f"{flag} {problem}"
    return ""


def main(args) -> int:
    from ..config import ConfigError, load_config

    use_journal_format()
    from ..inject import InjectionSpecError, parse_injections

    try:
        config = load_config(args.config)
        injections = parse_injections(args.inject)
    except (ConfigError, InjectionSpecError) as exc:
        print(f"companion run: {exc}", file=sys.stderr)
        return 2
    from mavlink_bridge.link import SigningKeyError

    problem = _url_problem(args)
    if problem:
        print(f"companion run: {problem}", file=sys.stderr)
        return 2
    try:
        if args.source == "mavsdk":
            from .mavsdk_runtime import run_mavsdk_service

            return run_mavsdk_service(args.mavlink, config, zenoh_config_file=args.zenoh_config,
                                      mavlink_out=args.mavlink_out, injections=injections)
        from .runtime import run_service

        return run_service(args.mavlink, config, zenoh_config_file=args.zenoh_config,
                           injections=injections, mavlink_out=args.mavlink_out)
    except SigningKeyError as exc:
        print(f"companion run: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # e.g. a malformed serial URL
        print(f"companion run: {exc}", file=sys.stderr)
        return 2
