"""``companion report DIR``: render report.html for an existing replay output folder."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dirs", nargs="+", type=Path, metavar="DIR",
                        help="replay output folder(s) holding estimates.csv, events.jsonl, summary.json")


def main(args: argparse.Namespace) -> int:
    from . import render_report

    status = 0
    for out_dir in args.dirs:
        if not (out_dir / "estimates.csv").exists() and not (out_dir / "summary.json").exists():
            log.error("%s: not a replay output folder (no estimates.csv or summary.json)", out_dir)
            status = 2
            continue
        path = render_report(out_dir)
        print(path)
    return status
