"""Where the live service's CPU goes, without sockets in: the synthetic autopilot
stream of ``bench_service_latency.py`` fed to the service's ``Engine`` in this process.

    python3 benchmarks/bench_service_cost.py [--imu-hz 200,50] [--seconds 30]

For each IMU rate, the CPU time (``time.process_time``: this process, Zenoh's threads
included) per second of flight, in % of one core, of:

* ``chain``     — the shared SampleChain alone, no fast-path sink (what a replay runs);
* ``engine``    — the Engine without a link (fast path and snapshots, nothing sent);
* ``mavlink``   — plus a real MAVLink link (udpout to a local socket nobody reads);
* ``zenoh``     — plus a real Zenoh session (the service's whole output side),

each once back to back (the frames as fast as the engine takes them) and once
``paced``: each frame handed over at its own time, sleeping in between, as a live
link does. The paced/back-to-back ratio is what running in real time costs the same
code (issue 15: caches and branch predictors are cold after every sleep on a shared
machine); the rest of the gap to ``bench_service_latency.py``'s service figure is the
receive side (socket reads, parsing). Frames are parsed before the clock starts. The
first 5 s (filter designs, warm-up) are not timed. ``--latency``: the IMU-to-ATTITUDE
latency modelled from the engine's own CPU time (``attitude_latency``), robust to the
machine's other load. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import random
import socket
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from benchmarks.bench_service_latency import synthetic_tick  # noqa: E402

WARMUP_S = 5.0
MODES = ("chain", "engine", "mavlink", "zenoh")


def frames(imu_hz: float, seconds: float):
    """[(message, wall offset s)] of the synthetic stream, parsed as the service would."""
    from mavlink_bridge import dialect

    m = dialect.mavlink
    mav, rx = m.MAVLink(None, srcSystem=1, srcComponent=1), m.MAVLink(None)
    rng = random.Random(1)
    out = []
    for i in range(int(seconds * imu_hz)):
        for msg in synthetic_tick(mav, rng, i, imu_hz):
            out.extend((x, i / imu_hz) for x in rx.parse_buffer(bytes(msg.pack(mav))))
    return out


def _engine(mode: str, config):
    from companion.service.engine import Engine, zenoh_factory_from_config
    from mavlink_bridge.link import MavLink

    link = factory = sink = None
    if mode in ("mavlink", "zenoh"):
        sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sink.bind(("127.0.0.1", 0))
        link = MavLink(f"udpout:127.0.0.1:{sink.getsockname()[1]}")
    if mode == "zenoh":
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        config = dataclasses.replace(config, zenoh=dataclasses.replace(
            config.zenoh, listen=f"tcp/127.0.0.1:{port}"))
        box = {}
        factory = zenoh_factory_from_config(config, None, lambda: box["e"].status(0.0))
    engine = Engine(config, link=link, zenoh_factory=factory)
    if factory is not None:
        box["e"] = engine
    if mode == "chain":
        engine.chain.core.on_fast = None  # a replay's core: no fast-path sink
    return engine, link, sink


def run(mode: str, paced: bool, msgs, config) -> float:
    """CPU % of one core over the timed part of ``msgs``."""
    engine, link, sink = _engine(mode, config)
    try:
        timed = [k for k, (_, t) in enumerate(msgs) if t >= WARMUP_S][0]
        for msg, t in msgs[:timed]:
            engine.on_message(msg, t)
        t0 = msgs[timed][1]
        span = msgs[-1][1] - t0
        wall0 = time.perf_counter()
        cpu0 = time.process_time()
        for msg, t in msgs[timed:]:
            if paced:
                d = wall0 + (t - t0) - time.perf_counter()
                if d > 0:
                    time.sleep(d)
            engine.on_message(msg, t)
            engine.tick(t)
        return 100.0 * (time.process_time() - cpu0) / span
    finally:
        engine.close()
        if link is not None:
            link.close()
        if sink is not None:
            sink.close()


def attitude_latency(msgs, config, before_slow: bool) -> dict:
    """IMU-to-ATTITUDE latency of the engine on an idle core, modelled from its own CPU
    time (``time.thread_time``: what the pipeline costs, not what the machine's other
    load adds): the frames go to the engine back to back (mavlink mode), each costing
    the thread CPU time it took; a frame is taken at its arrival time or when the
    previous one is done, whichever is later (one core, FIFO); an IMU sample's latency
    is its wait plus the CPU time from its ``on_message`` to its ATTITUDE's send.
    ``before_slow``: ``Core.fast_before_slow`` (the service's), else main's order before
    issue 15's last pass (``fast_first``: a slow epoch's ATTITUDE after the frontend's
    epoch). Socket and scheduler delays are not in it (``bench_service_latency.py``)."""
    engine, link, sink = _engine("mavlink", config)
    engine.chain.core.fast_before_slow = before_slow
    sent = {}
    send_attitude = link.send_attitude

    def timed_send(t_ms, *args):
        sent[t_ms] = time.thread_time()
        return send_attitude(t_ms, *args)

    link.send_attitude = timed_send
    lat, free_at, clock = [], -math.inf, time.thread_time
    try:
        timed = [k for k, (_, t) in enumerate(msgs) if t >= WARMUP_S][0]
        for msg, t in msgs[:timed]:
            engine.on_message(msg, t)
        for msg, t in msgs[timed:]:
            start = max(t, free_at)
            c0 = clock()
            engine.on_message(msg, t)
            engine.tick(t)
            c1 = clock()
            if msg.get_type() == "RAW_IMU":
                at = sent.pop(msg.time_usec // 1000, None)
                if at is not None:
                    lat.append(start - t + at - c0)
            free_at = start + (c1 - c0)
    finally:
        engine.close()
        link.close()
        sink.close()
    lat.sort()
    pick = lambda q: round(1e3 * lat[min(len(lat) - 1, int(round(q * (len(lat) - 1))))], 3)  # noqa: E731
    return {"samples": len(lat), "p50_ms": pick(0.5), "p99_ms": pick(0.99), "max_ms": pick(1.0)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--imu-hz", default="200,50")
    ap.add_argument("--seconds", type=float, default=30.0, help="timed flight seconds per run")
    ap.add_argument("--modes", default=",".join(MODES), help="comma-separated; '' = none")
    ap.add_argument("--latency", action="store_true",
                    help="also the IMU-to-ATTITUDE latency modelled from the engine's CPU time, "
                         "with a slow epoch's ATTITUDE before its work and after the frontend's")
    args = ap.parse_args()
    from companion.config import load_config
    from companion.prefilter import compiled
    from companion.service import design_store

    design_store.install()  # as the service: cached pre-filter designs, compiled kernels
    compiled.load()  # (the service loads them in the background; here before the clock)
    config = load_config()
    config = dataclasses.replace(config, service=dataclasses.replace(config.service,
                                                                     attitude_output="always"))
    out = {"load_average_1min": round(os.getloadavg()[0], 2), "cores": os.cpu_count(), "rates": []}
    for imu_hz in (float(x) for x in args.imu_hz.split(",")):
        msgs = frames(imu_hz, WARMUP_S + args.seconds)
        row = {"imu_rate_hz": imu_hz, "seconds": args.seconds}
        for mode in filter(None, args.modes.split(",")):
            fast = run(mode, False, msgs, config)
            paced = run(mode, True, msgs, config)
            row[mode] = {"back_to_back_pct": round(fast, 2), "paced_pct": round(paced, 2),
                         "paced_vs_back_to_back": round(paced / fast, 2) if fast > 0 else None}
        if args.latency:
            row["attitude_latency_cpu_model"] = {
                mode: attitude_latency(msgs, config, before)
                for mode, before in (("fast_first", False), ("fast_before_slow", True))}
        out["rates"].append(row)
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
