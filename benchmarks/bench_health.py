"""Health-monitor benchmark: detection, delay, isolation and false alarms.

Simulates clean flights (``companion.sim.simulate``), replays each through the full
pipeline (``companion.chain.SampleChain``, the chain ``companion replay`` runs)
once without faults and once per injected fault (``--inject`` syntax of
``companion.inject``), at a random start time per flight, and prints JSON:

* per fault case: detection rate, median / worst delay (s), isolation rate;
* hard failures (loss, stuck, jump) vs the 1 s goal, soft ones vs the 5 s goal;
* false alarms (any transition to suspect or failed) per flight hour on the clean
  replays of the same flights, and on the real ArduPlane log (engine cut at ~116 s,
  not a sensor fault).

Detection: the first transition of the injected sensor to suspect/failed after the
fault starts (``imu`` faults also count accel/gyro, which share the IMU stream).
Isolation: the *first* sensor to leave ok after the fault starts is the injected
one. The baseline for the ratios is the clean replay of the same flight.

Usage: ``python3 benchmarks/bench_health.py [--flights 2] [--duration 240]
[--clean-flights 15] [--seed 7]``.
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.config import load_config  # noqa: E402
from companion.inject import parse_injections  # noqa: E402
from companion.chain import SampleChain  # noqa: E402

from benchmarks.real_data import alfa_tlog  # noqa: E402

REAL_LOG = alfa_tlog()
HARD_MODES = ("loss", "stuck", "jump")
#: sensor:mode=value; magnitudes are several times the simulated sensors' noise
#: (sim noise, measured by the validators on clean flights: gyro ~0.004 rad/s,
#: accel ~0.25 m/s², mag ~0.007 G, airspeed ~0.05 m/s, baro ~0.2 m, AHRS ~0.003 rad)
CASES = (
    "imu:loss", "accel:loss", "gyro:loss", "mag:loss", "gps:loss", "airspeed:loss",
    "baro:loss", "ahrs:loss",
    "accel:stuck", "gyro:stuck", "mag:stuck", "gps:stuck", "airspeed:stuck", "baro:stuck",
    "ahrs:stuck",
    "gps:jump=50",
    "gyro:bias=0.05", "accel:bias=2.0", "mag:bias=20", "airspeed:bias=5", "baro:bias=15",
    "ahrs:bias=0.25",
    "gyro:drift=0.01", "airspeed:drift=0.3", "baro:drift=1.0", "gps:drift=2.0",
    "gyro:noise=0.05", "accel:noise=2.0", "mag:noise=10", "airspeed:noise=2.0",
    "baro:noise=3.0", "ahrs:noise=0.05", "gps:noise=10",
    "airspeed:scale=1.4", "gyro:scale=1.5", "gps:scale=1.3",
)
GROUP = {"imu": {"imu", "accel", "gyro"}}


def decode(path: Path):
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log

    decoder = Decoder()
    samples = []
    source = open_log(path)
    try:
        for msg, log_time in source:
            samples.extend(decoder.decode(msg, log_time))
    finally:
        source.close()
    return samples


def run(samples, injections=(), config=None):
    """Replay decoded samples; returns (events, log start time_boot, duration)."""
    chain = SampleChain(config or load_config(), parse_injections(injections))
    events, first, last = [], None, None
    for sample in samples:
        for snap in chain.push(sample):
            first = snap.time_s if first is None else first
            last = snap.time_s
            events.extend(snap.events)
    for snap in chain.flush():
        events.extend(snap.events)
    return events, chain.injector.log_start_s(), (last - first) if first is not None else 0.0


def alarms(events):
    return [e for e in events if e.state in ("suspect", "failed")]


def score_case(events, sensor, start_abs):
    after = [e for e in alarms(events) if e.time_s >= start_abs - 1e-6]
    ok = GROUP.get(sensor, {sensor})
    mine = [e for e in after if e.sensor in ok]
    detected = bool(mine)
    delay = (mine[0].time_s - start_abs) if detected else None
    isolated = bool(after) and after[0].sensor in ok
    first = after[0].sensor if after else None
    return detected, delay, isolated, first


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=2, help="faulty flights per case")
    ap.add_argument("--duration", type=float, default=240.0, help="flight length, s")
    ap.add_argument("--clean-flights", type=int, default=15,
                    help="clean flights for the false-alarm rate (>= 1 h in total by default)")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--cases", nargs="*", default=None, help="subset of CASES")
    args = ap.parse_args(argv)
    from companion.sim.runner import simulate

    rng = random.Random(args.seed)
    wall0 = time.perf_counter()
    tmp = Path(tempfile.mkdtemp(prefix="bench_health_"))
    n_flights = max(args.flights, args.clean_flights)
    flights = []
    for i in range(n_flights):
        res = simulate("pattern", duration_s=args.duration, seed=args.seed * 100 + i,
                       out_path=tmp / f"f{i}.tlog")
        flights.append(decode(Path(res.tlog_path if hasattr(res, "tlog_path") else tmp / f"f{i}.tlog")))

    clean_hours, clean_alarms, clean_detail = 0.0, 0, []
    for i, samples in enumerate(flights[:args.clean_flights]):
        events, _, dur = run(samples)
        a = alarms(events)
        clean_hours += dur / 3600.0
        clean_alarms += len(a)
        clean_detail += [f"flight {i} t={e.time_s:.1f} {e.sensor} {e.state}: {e.reason}" for e in a]

    cases = args.cases or CASES
    per_case = {}
    for spec in cases:
        sensor, mode = spec.split(":")[0], spec.split(":")[1].split("=")[0]
        rows = []
        for i in range(args.flights):
            start = rng.uniform(60.0, args.duration - 60.0)
            events, t0, _ = run(flights[i], [f"{spec}@{start:.1f}"])
            t0 = t0 if t0 is not None else 0.0
            rows.append(score_case(events, sensor, t0 + start))
        delays = [r[1] for r in rows if r[1] is not None]
        per_case[spec] = {
            "kind": "hard" if mode in HARD_MODES else "soft",
            "detected": sum(r[0] for r in rows) / len(rows),
            "median_delay_s": round(statistics.median(delays), 2) if delays else None,
            "worst_delay_s": round(max(delays), 2) if delays else None,
            "isolated": sum(r[2] for r in rows) / len(rows),
            "first_alarm": [r[3] for r in rows],
        }

    def summary(kind, goal):
        sel = [v for v in per_case.values() if v["kind"] == kind]
        if not sel:
            return {}
        det = statistics.mean(v["detected"] for v in sel)
        iso = statistics.mean(v["isolated"] for v in sel)
        worst = [v["worst_delay_s"] for v in sel if v["worst_delay_s"] is not None]
        within = sum(1 for v in sel if v["worst_delay_s"] is not None and v["worst_delay_s"] <= goal
                     and v["detected"] == 1.0)
        return {"cases": len(sel), "detection_rate": round(det, 3), "isolation_rate": round(iso, 3),
                "cases_all_detected_within_goal": within, "goal_s": goal,
                "median_of_worst_delays_s": round(statistics.median(worst), 2) if worst else None}

    real = {}
    if REAL_LOG.exists():
        events, _, dur = run(decode(REAL_LOG))
        a = alarms(events)
        real = {"duration_s": round(dur, 1), "false_alarms": len(a),
                "alarms": [f"t={e.time_s:.1f} {e.sensor} {e.state}: {e.reason}" for e in a]}
    out = {
        "flights": n_flights, "flight_duration_s": args.duration, "faulty_flights_per_case": args.flights,
        "clean": {"hours": round(clean_hours, 3), "false_alarms": clean_alarms,
                  "false_alarms_per_hour": round(clean_alarms / clean_hours, 3) if clean_hours else None,
                  "alarms": clean_detail[:20]},
        "real_arduplane_log": real,
        "hard": summary("hard", 1.0), "soft": summary("soft", 5.0),
        "cases": per_case,
        "wall_time_s": round(time.perf_counter() - wall0, 1),
    }
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
