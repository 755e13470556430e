"""The ``companion`` command. Each subcommand lives in its own module exposing
``add_arguments(parser)`` and ``main(args) -> int``; this file only routes.

Public, documented in README: ``replay``, ``simulate``, ``run``, ``report``, ``demo``,
``dashboard``.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from typing import List, Optional

from . import __version__
from .extras import missing_extra

DESCRIPTION = ("MAVLink companion-computer service: analytical-redundancy virtual sensors, "
               "an independent attitude EKF and sensor health; replays logs with the same core.")

#: subcommand -> (module, one-line help)
SUBCOMMANDS = {
    "replay": ("companion.replay_cli", "replay a .tlog/.bin log (or many) through the pipeline"),
    "simulate": ("companion.sim.cli", "simulate a flight with JSBSim and write a .tlog + truth"),
    "run": ("companion.service.cli", "run the live companion service on a MAVLink link"),
    "report": ("companion.report.cli", "render report.html for an existing replay output folder"),
    "demo": ("companion.demo", "simulate a flight with an AHRS loss and replay it (README demo)"),
    "dashboard": ("companion.dashboard.cli", "live fleet health from the services' Zenoh feeds"),
}


def build_parser(only: Optional[str] = None) -> argparse.ArgumentParser:
    """The parser; with ``only`` (a subcommand) the other subcommands are listed but their
    modules not imported (issue 15: ``simulate``'s imports scipy.signal, seconds of a
    restarted ``run``)."""
    parser = argparse.ArgumentParser(prog="companion", description=DESCRIPTION)
    parser.add_argument("--log-level", default="INFO", help="DEBUG, INFO, WARNING, ERROR")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if only is None or name == only:
            module = importlib.import_module(module_name)
            module.add_arguments(p)
            p.set_defaults(_module=module)
    return parser


def _subcommand(argv: List[str]) -> Optional[str]:
    """The first argument naming a subcommand (None: none, e.g. ``--help``); the value of
    ``--log-level`` (the only global option with one) is skipped."""
    it = iter(argv)
    for arg in it:
        if arg == "--log-level":
            next(it, None)
        elif arg in SUBCOMMANDS:
            return arg
    return None


#: the values of --log-level (any case)
LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")


def setup_logging(level: str) -> None:
    # journald-friendly: no timestamps (journald adds them), level and logger name.
    logging.basicConfig(stream=sys.stderr, level=getattr(logging, level.upper(), logging.INFO),
                        format="%(levelname)s %(name)s: %(message)s")


def main(argv: Optional[List[str]] = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    only = _subcommand(argv)
    args = build_parser(only).parse_args(argv)
    if not hasattr(args, "_module"):  # the guess was not the subcommand parsed: all of them
        args = build_parser().parse_args(argv)
    if args.log_level.upper() not in LOG_LEVELS:
        print(f"companion: --log-level must be one of {', '.join(LOG_LEVELS)}, "
              f"got {args.log_level!r}", file=sys.stderr)
        return 2
    setup_logging(args.log_level)
    try:
        return int(args._module.main(args) or 0)
    except ModuleNotFoundError as exc:
        message = missing_extra(exc)
        if message is None:
            raise
        print(f"companion {args.command}: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
