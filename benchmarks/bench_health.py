"""Health-monitor benchmark: detection, delay, isolation and false alarms.

Simulates clean flights (``companion.sim.simulate``), replays each through the full
pipeline (``companion.chain.SampleChain``, the chain ``companion replay`` runs)
once without faults and once per injected fault (``--inject`` syntax of
``companion.inject``), at a random start time per flight, and prints JSON:

* per fault case: detection rate, median / worst delay (s), isolation rate;
* hard failures (loss, stuck, jump) vs the 1 s goal, soft ones vs the 10 s goal
  (issue 14), both detection and isolation;
* false alarms (any transition to suspect or failed) per flight hour on the clean
  replays of the same flights, at each IMU rate of ``--rates`` (2.5, 10, 50 Hz:
  the scenario's ``imu_hz``, ATTITUDE at min(rate, 10) Hz);
* every real log at hand (``../shared/data/real``: the 10 Hz ArduPlane tlog, the
  2.5 Hz ALFA flights, the PX4 .ulg), replayed clean: 'failed' and 'suspect'
  transitions, absent sensors (none of these logs has a *sensor* fault; the ALFA
  flights have actuator failures).

``mag:interference`` is not an ``--inject`` mode: the benchmark adds a slowly
varying body-frame disturbance of 15-20 µT (magnitude period 40 s, direction
turning over 90 s) to every magnetometer sample after the start time.

Detection: the first transition of the injected sensor to suspect/failed after the
fault starts (``imu`` faults also count accel/gyro, which share the IMU stream).
Isolation: the *first* sensor to leave ok after the fault starts is the injected
one. The baseline for the ratios is the clean replay of the same flight.

Usage: ``python3 benchmarks/bench_health.py [--flights 2] [--duration 240]
[--clean-flights 15] [--rates 2.5 10 50] [--case-rates 10] [--seed 7]``;
``--quick`` (about 4 min on 2 shared cores): 1 clean and 1 faulty 180 s flight per
case at 10 Hz, 1 clean flight at each other rate, real logs.
"""

from __future__ import annotations

import argparse
import json
import math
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

from benchmarks.real_data import alfa_tlog, real_data_dir  # noqa: E402

REAL_DIR = real_data_dir()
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
    "mag:interference",
)
#: bench-only cases (not ``--inject`` syntax): sample transforms after the start
CUSTOM = ("mag:interference",)
GROUP = {"imu": {"imu", "accel", "gyro"}}


def decode(path: Path):
    if Path(path).suffix.lower() == ".ulg":
        from mavlink_bridge.ulog_source import UlogSource

        return list(UlogSource(path).samples())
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


def mag_interference(samples, start_rel: float):
    """A slowly varying magnetometer disturbance, 15-20 µT, body frame: magnitude
    17.5 + 2.5 sin(2πt/40 s) µT, direction turning in the body x-y plane over 90 s
    with a 0.5 vertical part (a current loop, a servo, a payload moving)."""
    import dataclasses
    import math

    from companion.samples import MagSample

    times = [s.time_s for s in samples if s.time_s is not None and math.isfinite(s.time_s)]
    t0 = min(times) if times else 0.0
    out = []
    for s in samples:
        if isinstance(s, MagSample) and s.time_s - t0 >= start_rel:
            u = s.time_s - t0 - start_rel
            amp = (17.5 + 2.5 * math.sin(2 * math.pi * u / 40.0)) * 0.01  # µT -> G
            a = 2 * math.pi * u / 90.0
            d = (math.cos(a), math.sin(a), 0.5)
            n = math.sqrt(sum(x * x for x in d))
            s = dataclasses.replace(s, field_gauss=tuple(f + amp * x / n
                                                         for f, x in zip(s.field_gauss, d)))
        out.append(s)
    return out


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


def simulate_flights(rate_hz: float, n: int, duration: float, seed: int, tmp: Path):
    """``n`` decoded "pattern" flights with the IMU at ``rate_hz``."""
    import dataclasses

    from companion.sim.runner import simulate
    from companion.sim.scenario import load_scenario

    sc = load_scenario("pattern")
    sc = dataclasses.replace(sc, telemetry=dataclasses.replace(
        sc.telemetry, imu_hz=rate_hz, attitude_hz=min(rate_hz, 10.0)))
    flights = []
    for i in range(n):
        path = tmp / f"r{rate_hz:g}_f{i}.tlog"
        simulate(sc, duration_s=duration, seed=seed * 100 + i, out_path=path)
        flights.append(decode(path))
    return flights


def clean_rate(flights):
    hours, found, detail = 0.0, 0, []
    for i, samples in enumerate(flights):
        events, _, dur = run(samples)
        a = alarms(events)
        hours += dur / 3600.0
        found += len(a)
        detail += [f"flight {i} t={e.time_s:.1f} {e.sensor} {e.state}: {e.reason}" for e in a]
    return {"hours": round(hours, 3), "false_alarms": found,
            "false_alarms_per_hour": round(found / hours, 3) if hours else None,
            "alarms": detail[:10]}


def fault_cases(flights, cases, duration, rng):
    per_case = {}
    for spec in cases:
        sensor, mode = spec.split(":")[0], spec.split(":")[1].split("=")[0]
        rows = []
        for samples in flights:
            start = rng.uniform(60.0, duration - 60.0)
            if spec in CUSTOM:
                events, t0, _ = run(mag_interference(samples, start))
            else:
                events, t0, _ = run(samples, [f"{spec}@{start:.1f}"])
            if t0 is None:  # a custom case (no --inject): the first finite sample time,
                # as mag_interference counts it (a NaN first sample made every delay NaN)
                t0 = min(x.time_s for x in samples if x.time_s is not None and math.isfinite(x.time_s))
            rows.append(score_case(events, sensor, t0 + start))
        delays = [r[1] for r in rows if r[1] is not None]
        per_case[spec] = {
            "kind": "hard" if mode in HARD_MODES else "soft",
            "detected": sum(r[0] for r in rows) / len(rows),
            "median_delay_s": round(statistics.median(delays), 2) if delays else None,
            "worst_delay_s": round(max(delays), 2) if delays else None,
            "isolated": sum(r[2] for r in rows) / len(rows),
            "delays_s": [None if r[1] is None else round(r[1], 2) for r in rows],
            "first_alarm": [r[3] for r in rows],
        }
    return per_case


def summary(per_case, kind, goal):
    """Share of injected faults detected (within ``goal`` s) and isolated."""
    sel = [v for v in per_case.values() if v["kind"] == kind]
    if not sel:
        return {}
    n = sum(len(v["delays_s"]) for v in sel)
    within = sum(1 for v in sel for d in v["delays_s"] if d is not None and d <= goal)
    det = sum(1 for v in sel for d in v["delays_s"] if d is not None)
    iso = sum(v["isolated"] * len(v["delays_s"]) for v in sel)
    worst = [v["worst_delay_s"] for v in sel if v["worst_delay_s"] is not None]
    return {"cases": len(sel), "injected": n, "detection_rate": round(det / n, 3),
            f"detected_within_{goal:g}s": round(within / n, 3), "isolation_rate": round(iso / n, 3),
            "missed": sorted({k for k, v in per_case.items() if v["kind"] == kind and v["detected"] < 1}),
            "median_of_worst_delays_s": round(statistics.median(worst), 2) if worst else None}


def real_logs():
    """Every real log at hand, replayed clean."""
    paths = [REAL_LOG] + sorted((REAL_DIR / "alfa_2hz").glob("*.tlog")) + sorted(REAL_DIR.glob("*.ulg"))
    out = {}
    for path in paths:
        if not path.exists():
            continue
        events, _, dur = run(decode(path))
        out[path.name] = {
            "duration_s": round(dur, 1),
            "failed": sum(1 for e in events if e.state == "failed"),
            "suspect": sum(1 for e in events if e.state == "suspect"),
            "absent": sorted(e.sensor for e in events if e.state == "absent"),
            "alarms": [f"t={e.time_s:.1f} {e.sensor} {e.state}: {e.reason}" for e in alarms(events)][:5]}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=2, help="faulty flights per case and case rate")
    ap.add_argument("--duration", type=float, default=240.0, help="flight length, s")
    ap.add_argument("--clean-flights", type=int, default=15,
                    help="clean flights per rate for the false-alarm rate (1 h per rate by default)")
    ap.add_argument("--rates", type=float, nargs="+", default=[2.5, 10.0, 50.0], help="IMU rates, Hz")
    ap.add_argument("--case-rates", type=float, nargs="+", default=[10.0],
                    help="IMU rates at which the fault cases run")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--cases", nargs="*", default=None, help="subset of CASES")
    ap.add_argument("--no-real", action="store_true", help="skip the real logs")
    ap.add_argument("--no-cases", action="store_true", help="false alarms only")
    ap.add_argument("--quick", action="store_true",
                    help="1 clean flight per rate, 1 faulty 180 s flight per case at 10 Hz")
    args = ap.parse_args(argv)
    if args.quick:
        args.flights, args.clean_flights, args.duration, args.case_rates = 1, 1, 180.0, [10.0]

    rng = random.Random(args.seed)
    wall0 = time.perf_counter()
    tmp = Path(tempfile.mkdtemp(prefix="bench_health_"))
    cases = () if args.no_cases else (args.cases or CASES)
    clean, per_rate = {}, {}
    for rate in sorted(set(args.rates) | set(args.case_rates)):
        n = max(args.clean_flights if rate in args.rates else 0,
                args.flights if rate in args.case_rates else 0)
        flights = simulate_flights(rate, n, args.duration, args.seed, tmp)
        if rate in args.rates:
            clean[f"{rate:g}_hz"] = clean_rate(flights[:args.clean_flights])
        if rate in args.case_rates and cases:
            per_rate[f"{rate:g}_hz"] = fault_cases(flights[:args.flights], cases, args.duration, rng)
    all_cases = {f"{r}:{k}": v for r, pc in per_rate.items() for k, v in pc.items()}
    out = {
        "flight_duration_s": args.duration, "faulty_flights_per_case": args.flights,
        "clean": clean,
        "real_logs": {} if args.no_real else real_logs(),
        "hard": summary(all_cases, "hard", 1.0), "soft": summary(all_cases, "soft", 10.0),
        "isolated_all": round(sum(v["isolated"] * len(v["delays_s"]) for v in all_cases.values())
                              / max(1, sum(len(v["delays_s"]) for v in all_cases.values())), 3),
        "cases": per_rate,
        "wall_time_s": round(time.perf_counter() - wall0, 1),
    }
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
