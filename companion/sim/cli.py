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
    parser.add_argument("--out", help="output FLIGHT.tlog (FLIGHT.truth.csv is written beside it)")
    parser.add_argument("--list", action="store_true", help="list the built-in scenarios and exit")


def main(args: argparse.Namespace) -> int:
    from .runner import simulate
    from .scenario import ScenarioError, builtin_names, load_scenario

    if args.list:
        for name in builtin_names():
            sc = load_scenario(name)
            print(f"{name:18s} {sc.telemetry.profile:9s} {sc.telemetry.imu_hz:5.0f} Hz IMU  "
                  f"{sc.description}")
        return 0
    if not args.out:
        log.error("--out FLIGHT.tlog is required")
        return 2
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
