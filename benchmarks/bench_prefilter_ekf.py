"""Pre-filter on vs off: EKF roll/pitch against the simulator's truth (issue 13, cause 2).

    python3 benchmarks/bench_prefilter_ekf.py [--quick] [--rates 2.5,10,50] [--cases none,low_rpm]

For every IMU rate and vibration case one short JSBSim flight is simulated (the same
flight for both runs: level legs, a 30° and a 45° turn, an RPM reduction to idle, in
moderate turbulence with a steady wind, telemetry jitter as on a real link) and
replayed twice through the whole pipeline (``SampleChain``: time base → pre-filter →
EKF → estimators → health), once with ``[prefilter] enabled = false``. Printed per
flight: EKF roll/pitch RMS against truth on the rows where both runs have a value,
``on - off`` (target: never more than +0.1°), availability of each and its RMS on
its own rows (the only figure when the other run never started), and what the
pre-filter did (mode or bypass reason, re-designs, mean accelerometer delay, share
of samples on a variable-bandwidth bank).

Vibration cases: ``none`` (no engine or structural vibration), ``engine`` (the
simulator's default propeller harmonics, shaft orders 1 and 2), ``low_rpm`` (the
harmonics plus the thesis's ch. 4 case: a 1.3-4.3 Hz structural vibration of
0.35 m/s² while the engine is below 1300 RPM). Quick mode: 90 s flights, rates
2.5/10/50/250 Hz, cases none and low_rpm. One JSON document on stdout.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from companion.config import config_from_mapping  # noqa: E402
from companion.chain import SampleChain  # noqa: E402
from companion.samples import ImuSample  # noqa: E402

VIBRATION = {
    "none": "orders = [1.0]\namp_x_m_s2 = [0.0]\namp_y_m_s2 = [0.0]\namp_z_m_s2 = [0.0]\n",
    "engine": "",
    "low_rpm": ("low_active_below_rpm = 1300.0\nlow_rpm = [850.0, 1300.0]\n"
                "low_hz = [1.3, 4.3]\nlow_amp_m_s2 = 0.35\n"),
}

MANOEUVRES = """
[[manoeuvre]]
kind = "level"
duration_s = 20.0
[[manoeuvre]]
kind = "turn"
bank_deg = 30.0
turn_deg = 120.0
[[manoeuvre]]
kind = "rpm_reduction"
throttle = 0.0
ramp_s = 4.0
duration_s = 25.0
ias_m_s = 45.0
[[manoeuvre]]
kind = "level"
duration_s = 10.0
ias_m_s = 50.0
[[manoeuvre]]
kind = "turn"
bank_deg = 45.0
turn_deg = -180.0
[[manoeuvre]]
kind = "level"
duration_s = 30.0
"""


def scenario_toml(rate_hz: float, case: str, duration_s: float) -> str:
    """A short flight at ``rate_hz`` with vibration ``case`` (moderate turbulence)."""
    integration = 250.0 if (250.0 / rate_hz).is_integer() and not (200.0 / rate_hz).is_integer() \
        else 200.0
    return f"""name = "prefilter_ekf_{rate_hz:g}hz_{case}"
description = "pre-filter on/off benchmark flight"
duration_s = {duration_s}

[sim]
integration_hz = {integration}
control_hz = 50.0

[initial]
alt_msl_m = 1000.0
heading_deg = 60.0
ias_m_s = 50.0

[atmosphere]
turbulence = "moderate"
wind = [ {{ alt_msl_m = 0.0, speed_m_s = 6.0, from_deg = 250.0 }} ]

[telemetry]
profile = "ardupilot"
imu_hz = {rate_hz}
attitude_hz = {min(rate_hz, 10.0)}
gps_msg_hz = 5.0
vfr_hud_hz = {min(rate_hz, 4.0)}
global_position_hz = {min(rate_hz, 4.0)}
wind_hz = {min(rate_hz, 2.0)}
vibration_hz = 0.0

[sensors.vibration]
{VIBRATION[case]}
{MANOEUVRES}"""


def simulate(rate_hz: float, case: str, duration_s: float, seed: int, workdir: Path) -> Path:
    from companion.sim import simulate as sim

    path = workdir / f"flight_{rate_hz:g}_{case}.toml"
    path.write_text(scenario_toml(rate_hz, case, duration_s))
    return sim(path, seed=seed, out_path=workdir / f"flight_{rate_hz:g}_{case}.tlog").tlog_path


def decoded_samples(tlog: Path):
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log

    source, decoder = open_log(tlog), Decoder()
    try:
        return [s for m, t in source for s in decoder.decode(m, t)]
    finally:
        source.close()


def replay(samples, enabled: bool) -> dict:
    """Whole pipeline; EKF roll/pitch per output row and the pre-filter's diagnostics."""
    chain = SampleChain(config_from_mapping({"prefilter": {"enabled": enabled}}))
    times, roll, pitch, delays, variable = [], [], [], [], 0
    imu = 0
    diag = {}
    t0 = time.process_time()
    for sample in samples:
        for snap in chain.push(sample):
            v = snap.values
            times.append(snap.time_s)
            roll.append(v.get("ekf_roll"))
            pitch.append(v.get("ekf_pitch"))
            diag = snap.diagnostics.get("prefilter", diag)
            if diag.get("periodic"):
                variable += 1
            if v.get("accel_delay") is not None:
                delays.append(v["accel_delay"])
        imu += isinstance(sample, ImuSample) and sample.instance == 0
    cpu = time.process_time() - t0
    as_deg = lambda xs: np.array([np.nan if x is None else math.degrees(x) for x in xs])  # noqa: E731
    return {"t": np.array(times), "roll": as_deg(roll), "pitch": as_deg(pitch),
            "diag": diag, "mean_delay_s": float(np.mean(delays)) if delays else 0.0,
            "variable_share": variable / max(len(times), 1), "cpu_us_per_imu": 1e6 * cpu / max(imu, 1)}


def truth_of(tlog: Path):
    d = np.genfromtxt(str(tlog).replace(".tlog", ".truth.csv"), delimiter=",", names=True,
                      usecols=(0, 1, 2))
    return d["time_boot_s"], d["roll_deg"], d["pitch_deg"]


def compare(tlog: Path, on: dict, off: dict) -> dict:
    tt, tr, tp = truth_of(tlog)
    t = np.intersect1d(on["t"], off["t"])  # output rows of both runs
    inside = (t >= tt[0]) & (t <= tt[-1])
    err = {}
    for name, run in (("on", on), ("off", off)):
        i = np.searchsorted(run["t"], t)
        er = (run["roll"][i] - np.interp(t, tt, tr) + 180.0) % 360.0 - 180.0
        ep = run["pitch"][i] - np.interp(t, tt, tp)
        err[name] = (er, ep, inside & np.isfinite(er) & np.isfinite(ep))
    both = err["on"][2] & err["off"][2]
    rms = lambda e: float(np.sqrt(np.mean(e[both] ** 2))) if both.any() else None  # noqa: E731
    out = {}
    for name in ("on", "off"):
        er, ep, ok = err[name]
        own = lambda e: _r(np.sqrt(np.mean(e[ok] ** 2))) if ok.any() else None  # noqa: E731
        out[name] = {"roll_deg": _r(rms(er)), "pitch_deg": _r(rms(ep)),
                     "availability": round(float(ok.sum() / max(inside.sum(), 1)), 3),
                     # on the run's own rows (when the other run never started)
                     "own_rows_roll_deg": own(er), "own_rows_pitch_deg": own(ep)}
    out["on_minus_off_deg"] = {k: _r(out["on"][k] - out["off"][k])
                               for k in ("roll_deg", "pitch_deg")
                               if out["on"][k] is not None and out["off"][k] is not None}
    out["scored_rows"] = int(both.sum())
    d = on["diag"]
    out["prefilter"] = {"mode": d.get("mode"), "bypass_reason": d.get("bypass_reason"),
                        "rate_hz": _r(d.get("rate_hz"), 2),
                        "redesigns": (d.get("counters") or {}).get("redesigns"),
                        "mean_accel_delay_s": round(on["mean_delay_s"], 3),
                        "variable_bandwidth_share": round(on["variable_share"], 3)}
    out["cpu_us_per_imu_sample"] = {"on": round(on["cpu_us_per_imu"]), "off": round(off["cpu_us_per_imu"])}
    return out


def _r(x, nd=3):
    return None if x is None else round(float(x), nd)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--rates", help="comma-separated IMU rates, Hz")
    ap.add_argument("--cases", help="comma-separated vibration cases: " + ",".join(VIBRATION))
    ap.add_argument("--duration", type=float, help="flight length, s")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    rates = ([float(r) for r in args.rates.split(",")] if args.rates else
             [2.5, 10.0, 50.0, 250.0] if args.quick else [2.5, 10.0, 50.0, 100.0, 250.0])
    cases = (args.cases.split(",") if args.cases else
             ["none", "low_rpm"] if args.quick else ["none", "engine", "low_rpm"])
    duration = args.duration or (90.0 if args.quick else 150.0)
    flights = []
    worst = -math.inf
    with tempfile.TemporaryDirectory(prefix="bench_prefilter_ekf_") as tmp:
        for rate in rates:
            for case in cases:
                tlog = simulate(rate, case, duration, args.seed, Path(tmp))
                samples = decoded_samples(tlog)
                result = compare(tlog, replay(samples, True), replay(samples, False))
                flights.append({"imu_hz": rate, "vibration": case, **result})
                worst = max([worst] + list(result["on_minus_off_deg"].values()))
                print(f"{rate:g} Hz {case}: on {result['on']} off {result['off']}", file=sys.stderr)
    print(json.dumps({"duration_s": duration, "seed": args.seed, "flights": flights,
                      "worst_on_minus_off_deg": _r(worst),
                      "target_on_minus_off_deg": 0.1,
                      "target_met": bool(worst <= 0.1)}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
