"""``companion simulate``: write a simulated flight (.tlog + .truth.csv)."""

from __future__ import annotations

import argparse
import json
import logging

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from .scenario import builtin_names

    parser.add_argument("--scenario", default="pattern",
                        help=f"built-in name ({', '.join(builtin_names())}) or a TOML file")
    parser.add_argument("--duration", type=float, default=None,
                        help="flight length in seconds (default: the scenario's)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (same seed, same files)")
    parser.add_argument("--out", required=True, help="output FLIGHT.tlog (FLIGHT.truth.csv beside it)")


def main(args: argparse.Namespace) -> int:
    from .runner import simulate
    from .scenario import ScenarioError

    try:
        res = simulate(args.scenario, duration_s=args.duration, seed=args.seed, out_path=args.out)
    except (ScenarioError, ValueError) as exc:
        log.error("%s", exc)
        return 2
    except OSError as exc:  # unwritable output folder, full disk ...
        log.error("cannot write the flight: %s", exc)
        return 1
    print(json.dumps({"tlog": str(res.tlog_path), "truth": str(res.truth_path),
                      "scenario": res.scenario.name, "duration_s": res.duration_s,
                      "seed": res.seed, "messages": res.message_counts}))
    return 0
