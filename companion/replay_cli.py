"""``companion replay LOG --out DIR [--inject SPEC]... [--config FILE] [--no-progress]``

Public interface (README "companion replay"). LOG may also be a folder or a glob
(many logs in parallel, one output folder each) and ``--report`` renders
``report.html``; ``--realtime [--speed X]`` plays the log out over MAVLink and
Zenoh as if live.
"""

from __future__ import annotations

import glob
import logging
import sys
from pathlib import Path

from .config import ConfigError, load_config
from .inject import InjectionSpecError, parse_injections

log = logging.getLogger(__name__)


def add_arguments(p) -> None:
    p.add_argument("log", help="a .tlog, .bin or .ulg file, or a folder / glob of them")
    p.add_argument("--out", help="output folder (required, except with --realtime)")
    p.add_argument("--inject", action="append", default=[], metavar="SPEC",
                   help="SENSOR:MODE[=VALUE]@START[:END], repeatable (e.g. ahrs:loss@120)")
    p.add_argument("--config", help="TOML configuration file")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--report", action="store_true", help="also write report.html")
    p.add_argument("--jobs", type=int, default=None, help="parallel logs (default: all cores)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run the batch on this Dask scheduler, one task per log (extra [fleet])")
    p.add_argument("--realtime", action="store_true",
                   help="play the log at its own pace over MAVLink/Zenoh (service outputs)")
    p.add_argument("--speed", type=float, default=None,
                   help="with --realtime: playback speed factor (default 1)")
    p.add_argument("--mavlink-out", action="append", default=None, metavar="URL",
                   help="with --realtime: where to publish MAVLink, repeatable "
                        "(default udpout:127.0.0.1:14551)")
    p.add_argument("--zenoh-config", help="with --realtime: Zenoh configuration file")


def _expand(pattern: str):
    from mavlink_bridge.logs import is_log_file

    path = Path(pattern)
    if path.is_dir():
        return sorted(p for p in path.rglob("*") if is_log_file(p))
    if any(ch in pattern for ch in "*?["):
        return sorted(Path(p) for p in glob.glob(pattern, recursive=True) if is_log_file(Path(p)))
    return None


#: options that mean something only with --realtime, and those it would ignore
REALTIME_ONLY = ("speed", "mavlink_out", "zenoh_config")
NOT_REALTIME = ("out", "report", "jobs", "scheduler")


def _ignored_options(args) -> list:
    """Options this command line would silently ignore (refused, exit 2)."""
    given = [n for n in (NOT_REALTIME if args.realtime else REALTIME_ONLY)
             if getattr(args, n, None) not in (None, False)]
    return ["--" + n.replace("_", "-") for n in given]


def _value_problem(args) -> str:
    """A numeric option out of its range ('' if none): refused, exit 2, not run as
    some other value (``--speed 0`` was 1x, ``--jobs 0`` all cores)."""
    import math

    if args.speed is not None and not (math.isfinite(args.speed) and args.speed > 0):
        return f"--speed must be a finite number > 0, got {args.speed}"
    if args.jobs is not None and args.jobs < 1:
        return f"--jobs must be >= 1, got {args.jobs}"
    from mavlink_bridge.connection_url import url_problem

    for url in args.mavlink_out or ():
        problem = url_problem(url)
        if problem:
            return f"--mavlink-out {problem}"
    return ""


def main(args) -> int:
    """``companion replay``; Ctrl-C anywhere in it is exit 130 without a traceback (a
    single log's replay also keeps its output and writes its summary, see below)."""
    try:
        return _main(args)
    except KeyboardInterrupt:
        where = f"; output so far kept in {args.out}" if args.out else ""
        print(f"companion replay: interrupted{where}", file=sys.stderr)
        return 130


def _main(args) -> int:
    problem = _value_problem(args)
    if problem:
        print(f"companion replay: {problem}", file=sys.stderr)
        return 2
    ignored = _ignored_options(args)
    if ignored:
        mode = "with --realtime" if args.realtime else "without --realtime"
        print(f"companion replay: {', '.join(ignored)} would be ignored {mode}", file=sys.stderr)
        return 2
    if not args.realtime and not args.out:
        print("companion replay: --out DIR is required (except with --realtime)", file=sys.stderr)
        return 2
    try:
        injections = parse_injections(args.inject)
        config = load_config(args.config)
    except (InjectionSpecError, ConfigError) as exc:
        print(f"companion replay: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else None
    many = _expand(args.log)
    if many is None and getattr(args, "scheduler", None) and Path(args.log).is_file():
        many = [Path(args.log)]  # one log on the cluster: still a batch (index, fleet view)
    if many is not None:
        if not many:
            print(f"companion replay: no logs match {args.log}", file=sys.stderr)
            return 2
        if args.realtime:
            print("companion replay: --realtime plays one log file, not a folder or glob",
                  file=sys.stderr)
            return 2
        from .batch import run_batch
        from .fleet.dask_batch import SchedulerError

        try:
            index = run_batch(many, out, injections=args.inject, config_path=args.config,
                              report=args.report, jobs=args.jobs, scheduler=args.scheduler)
        except SchedulerError as exc:
            print(f"companion replay: {exc}", file=sys.stderr)
            return 2
        print(f"{len(many)} logs replayed; index: {index}")
        return 0
    if not Path(args.log).exists():
        print(f"companion replay: {args.log}: no such file", file=sys.stderr)
        return 2
    if args.realtime:
        from .service.realtime import run_realtime_replay

        from .service.realtime import DEFAULT_MAVLINK_OUT

        from .service.zenoh_feed import ZenohConfigError

        try:
            return run_realtime_replay(Path(args.log), speed=args.speed or 1.0, config=config,
                                       injections=injections,
                                       mavlink_out=args.mavlink_out or [DEFAULT_MAVLINK_OUT],
                                       zenoh_config=args.zenoh_config)
        except (ZenohConfigError, ValueError) as exc:  # can never work (pymavlink's syntax too)
            print(f"companion replay: {exc}", file=sys.stderr)
            return 2
        except OSError as exc:  # an output that does not open (no such host, a busy port)
            print(f"companion replay: {exc}", file=sys.stderr)
            return 1
    from .replay import replay_log

    try:
        summary = replay_log(args.log, out, injections=injections, config=config,
                             progress=not args.no_progress and sys.stderr.isatty())
    except KeyboardInterrupt:
        print(f"companion replay: interrupted; output so far kept in {out} "
              f"(summary.json has \"interrupted\": true)", file=sys.stderr)
        return 130
    if args.report:
        from .report import render_report

        report = render_report(out)
        print(f"report:    {report}")
    print_summary(summary, out)
    return 0


def print_summary(summary: dict, out: Path) -> None:
    print(f"replayed {summary['input']}: {summary['messages_read']} messages, "
          f"{summary['bad_frames']} bad frames, {summary['flight_duration_s']:.1f} s of flight "
          f"in {summary['wall_time_s']:.2f} s ({summary['realtime_factor']}x real time)")
    print(f"estimates: {out / 'estimates.csv'} ({summary['rows']} rows)")
    print(f"events:    {out / 'events.jsonl'} ({summary['events']} health transitions)")
    print(f"summary:   {out / 'summary.json'}")
    scored = {}
    for name, s in summary["estimators"].items():
        unit = "deg" if "rms_deg" in s else "m_s"
        if s.get(f"rms_{unit}") is not None:
            scored[name] = (s, unit)
    if scored:
        width = max(len(k) for k in scored)
        print("accuracy against the recorded attitude and GPS:")
        for name, (s, unit) in scored.items():
            label = "deg" if unit == "deg" else "m/s"
            print(f"  {name:<{width}}  rms {s[f'rms_{unit}']:7.2f} {label:<3}  "
                  f"max {s[f'max_{unit}']:7.2f} {label:<3}  available {100 * s['availability']:5.1f} %")
