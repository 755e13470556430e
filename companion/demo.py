"""``companion demo [--out DIR]``: the README's first command.

Simulates the bundled default flight (JSBSim, traffic pattern with turns, no
network, no hardware), then replays it with the hardware AHRS lost mid-flight, so
the virtual attitude has to stand in for it, and renders the report. Prints where
every result is.
"""

from __future__ import annotations

import logging
from pathlib import Path

log = logging.getLogger(__name__)

DEFAULT_SCENARIO = "pattern"


def add_arguments(p) -> None:
    p.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    p.add_argument("--scenario", default=DEFAULT_SCENARIO, help="built-in scenario name or TOML file")
    p.add_argument("--duration", type=float, default=None, help="seconds of flight (default: scenario's)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--no-report", action="store_true", help="skip report.html")


def main(args) -> int:
    from .replay import replay_log
    from .replay_cli import print_summary
    from .sim import simulate

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    flight = out / "flight.tlog"
    print(f"simulating scenario '{args.scenario}' with JSBSim ...")
    sim = simulate(scenario=args.scenario, duration_s=args.duration, seed=args.seed, out_path=flight)
    duration = float(getattr(sim, "duration_s", 0.0) or args.duration or 300.0)
    loss_at = round(duration / 2.0)
    spec = f"ahrs:loss@{loss_at}"
    print(f"flight:    {flight} ({duration:.0f} s) + truth {flight.with_suffix('.truth.csv')}")
    print(f"replaying with the autopilot's attitude lost at {loss_at} s (--inject {spec}) ...")
    replay_dir = out / "replay"
    summary = replay_log(flight, replay_dir, injections=[spec])
    print_summary(summary, replay_dir)
    _print_stand_in(summary, spec)
    if not args.no_report:
        try:
            from .report import render_report
        except ImportError as exc:  # pragma: no cover - report package always ships
            log.warning("report not rendered: %s", exc)
        else:
            print(f"report:    {render_report(replay_dir)}")
    return 0


def _print_stand_in(summary: dict, spec: str) -> None:
    """The demo's headline: how well the virtual attitude stood in for the lost AHRS,
    against the simulator's truth (``summary.json["estimators_vs_truth"]``)."""
    truth = summary.get("estimators_vs_truth") or {}
    window = f"during {spec}"
    parts = []
    for col, label in (("roll_deg", "roll"), ("pitch_deg", "pitch"), ("heading_deg", "heading")):
        rms = (truth.get(col) or {}).get(window, {}).get("rms")
        if rms is not None:
            parts.append(f"{label} {rms:.2f} deg")
    if parts:
        print("while the AHRS was lost, the virtual attitude vs the simulator's truth (RMS): "
              + ", ".join(parts))
