"""Airspeed-drift observability: can a pitot ramp be told from the wind within 10 s?

Issue 14 asks for soft faults within 10 s, ``airspeed:drift=0.3`` (0.3 m/s per s)
included; ``airspeed~gps_wind`` (``health/checks_air.py``) needs 16-26 s. This
script measures, on the same JSBSim "pattern" flights as ``bench_health.py``
(seeds ``seed*100+i``) at each IMU rate, and on the real 10 Hz log, what limits it.
Per flight it replays the full chain clean and with the drift injected at
``--onset`` s, records the check's inputs and residual at every epoch, and prints
JSON with, for each residual variant, the clean max |r|, the largest change of r over
10 s (the drift's own 10 s change is 3.0 m/s before any absorption) and, on the
drift flight, r 10 s after the onset:

* ``check``: the residual as the monitor computes it (learned wind, τ 20 s, gated);
* ``oracle_steady_wind``: the measured TAS and GPS velocity against the simulator's
  *true* steady wind (``wind_steady_*`` of the truth sidecar) - what is left is the
  gust along the air velocity plus sensor errors; no real estimator can do better;
* ``heading_free_wind``: the wind learned from the residual alone (moved along
  the air direction by −r, τ 20 s; no AHRS heading), so heading errors do not leak
  into the wind when the aircraft turns;
* ``glr``: a generalised likelihood-ratio test for a ramp onset within the last
  5-30 s on the check's residual sampled at 1 s, the residual modelled as AR(1)
  fitted on the clean flights of the run (a wind that wanders); printed as the
  clean maximum of √(2 ln Λ) against its value 5 / 10 / 15 s after the onset.

Usage: ``python3 benchmarks/bench_airspeed_drift.py [--rates 2.5 10 50] [--flights 2]
[--onset 100] [--no-real]`` (2 shared cores: about 30 s per flight at 10 Hz, its
simulation and both replays; the defaults took 129 s, ``--rates 10 --flights 15``
412 s).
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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.bench_health import REAL_LOG, decode, simulate_flights  # noqa: E402
from companion.chain import SampleChain  # noqa: E402
from companion.config import load_config  # noqa: E402
from companion.inject import parse_injections  # noqa: E402

CHECK = "airspeed~gps_wind"


def record(samples, injections=()):
    """Replay; per epoch of the airspeed check: (t, tas_t, tas, gps_t, vn, ve, vd, yaw,
    residual|nan). Returns (array, log start)."""
    chain = SampleChain(load_config(), parse_injections(injections))
    monitor = next(c for c in chain.core.components if hasattr(c, "checks"))
    check = monitor.checks.by_name[CHECK]
    rows = []
    evaluate = check.evaluate

    def recording(now, epoch):
        status = evaluate(now, epoch)
        g, tas, ahrs = check.buf.latest_gps(), check.buf.tas, epoch.ahrs
        if g is not None and g[4] is not None and tas is not None and ahrs is not None \
                and now - g[0] <= 1.0 and now - tas[0] <= 1.0:
            r = check.residual.status.residual
            rows.append((now, tas[0], tas[1], g[0], g[4], g[5], g[6] or 0.0, ahrs.yaw_rad,
                         math.nan if r is None else r))
        return status

    check.evaluate = recording
    for sample in samples:
        chain.push(sample)
    chain.flush()
    return np.array(rows), chain.injector.log_start_s()


def low_pass(t, x, tau=1.0):
    """The check's first-order filter (τ 1 s, ``ResidualSpec.filter_tau_s``)."""
    out = np.empty_like(x)
    out[0] = x[0]
    for i in range(1, len(x)):
        dt = min(max(t[i] - t[i - 1], 0.0), 1.0)
        out[i] = out[i - 1] + dt / (tau + dt) * (x[i] - out[i - 1])
    return out


def horizontal_tas(rec):
    """√(V² − v_D²): the horizontal air speed with no angle of attack in it."""
    return np.sqrt(np.maximum(rec[:, 2] ** 2 - rec[:, 6] ** 2, 0.0))


def oracle(rec, truth):
    """Measured TAS and GPS velocity against the true steady wind."""
    tt = truth["time_boot_s"]
    wn = np.interp(rec[:, 0], tt, truth["wind_steady_n_m_s"])
    we = np.interp(rec[:, 0], tt, truth["wind_steady_e_m_s"])
    r = horizontal_tas(rec) - np.hypot(rec[:, 4] - wn, rec[:, 5] - we)
    return low_pass(rec[:, 0], r)


def heading_free(rec, tau=20.0):
    """Wind learned from r alone: w ← w − k·r·û_air (the along-air component only)."""
    h = horizontal_tas(rec)
    w = [rec[0, 4] - h[0] * math.cos(rec[0, 7]), rec[0, 5] - h[0] * math.sin(rec[0, 7])]
    r = np.empty(len(rec))
    for i, row in enumerate(rec):
        an, ae = row[4] - w[0], row[5] - w[1]
        a = math.hypot(an, ae)
        r[i] = h[i] - a
        dt = 0.0 if i == 0 else min(max(row[0] - rec[i - 1, 0], 0.0), 1.0)
        k = dt / (tau + dt)
        if a > 1.0:
            w[0] -= k * r[i] * an / a
            w[1] -= k * r[i] * ae / a
    return low_pass(rec[:, 0], r)


def after_warmup(t, x, warm=30.0):
    keep = (t >= t[0] + warm) & np.isfinite(x)
    return t[keep], x[keep]


def figures(t, x, onset=None):
    """max |r|, max |r(t) − r(t − 10 s)| (before the onset when given), r at onset + 10 s."""
    t, x = after_warmup(t, x)
    pre = t < onset if onset is not None else np.ones(len(t), bool)
    j = np.searchsorted(t, t - 10.0)
    change = np.where(t - 10.0 >= t[0], np.abs(x - x[np.clip(j, 0, None)]), 0.0)
    out = {"max_abs_m_s": round(float(np.abs(x[pre]).max()), 2),
           "max_10s_change_m_s": round(float(change[pre].max()), 2)}
    if onset is not None:
        out["at_onset_plus_10s_m_s"] = round(float(np.interp(onset + 10.0, t, x)), 2)
    return out


def one_hz(t, x):
    t, x = after_warmup(t, x)
    grid = np.arange(t[0], t[-1], 1.0)
    return grid, np.interp(grid, t, x)


def fit_ar1(series):
    x = np.concatenate([s[:-1] for s in series])
    y = np.concatenate([s[1:] for s in series])
    phi = float(x @ y / (x @ x))
    return phi, float(np.mean((y - phi * x) ** 2))


def glr(x, phi, q, shortest=5, longest=30):
    """√(2 ln Λ) of a ramp r = s·(t − t₀) (s free, t₀ in the last 5-30 samples) in an
    AR(1) residual: the innovations e_t = r_t − φ·r_{t−1} carry s·g_j with
    g_j = j − φ·(j − 1), j the steps since t₀; Λ maximised over s is
    exp((Σ e·g)² / (2 q Σ g²))."""
    e = np.r_[0.0, x[1:] - phi * x[:-1]]
    out = np.zeros(len(x))
    for t in range(len(x)):
        best = 0.0
        for k in range(shortest, min(longest, t) + 1):
            j = np.arange(1, k + 1)
            g = j - phi * (j - 1)
            s = float(e[t - k + 1:t + 1] @ g)
            best = max(best, s * s / (q * float(g @ g)))
        out[t] = math.sqrt(best)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", type=float, nargs="+", default=[2.5, 10.0, 50.0])
    ap.add_argument("--flights", type=int, default=2, help="flights per rate")
    ap.add_argument("--duration", type=float, default=240.0)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--onset", type=float, default=100.0, help="drift onset, s after log start")
    ap.add_argument("--drift", type=float, default=0.3, help="m/s per s")
    ap.add_argument("--no-real", action="store_true")
    args = ap.parse_args(argv)
    from companion.sim.truth import read_truth_csv

    wall0 = time.perf_counter()
    tmp = Path(tempfile.mkdtemp(prefix="bench_airspeed_drift_"))
    flights, clean_glr_inputs, drift_series = {}, [], {}
    for rate in args.rates:
        for i, samples in enumerate(simulate_flights(rate, args.flights, args.duration, args.seed, tmp)):
            name = f"{rate:g}_hz_f{i}"
            truth = read_truth_csv(tmp / f"r{rate:g}_f{i}.truth.csv")
            clean, _ = record(samples)
            faulty, t0 = record(samples, [f"airspeed:drift={args.drift:g}@{args.onset:g}"])
            onset = t0 + args.onset
            t = clean[:, 0]
            flights[name] = {"clean": {
                "check": figures(t, clean[:, 8]),
                "oracle_steady_wind": figures(t, oracle(clean, truth)),
                "heading_free_wind": figures(t, heading_free(clean))}, "drift": {
                "check": figures(faulty[:, 0], faulty[:, 8], onset),
                "oracle_steady_wind": figures(faulty[:, 0], oracle(faulty, truth), onset),
                "heading_free_wind": figures(faulty[:, 0], heading_free(faulty), onset)}}
            clean_glr_inputs.append((name, one_hz(t, clean[:, 8])[1]))
            drift_series[name] = (onset,) + one_hz(faulty[:, 0], faulty[:, 8])
    real = {}
    if not args.no_real and REAL_LOG.exists():
        rec, _ = record(decode(REAL_LOG))
        real = {"check": figures(rec[:, 0], rec[:, 8])}
        clean_glr_inputs.append(("real_10hz", one_hz(rec[:, 0], rec[:, 8])[1]))
    phi, q = fit_ar1([x for _, x in clean_glr_inputs])
    g = {"ar1_phi": round(phi, 3), "innovation_sd_m_s": round(math.sqrt(q), 3),
         "clean_max": {n: round(float(glr(x, phi, q).max()), 2) for n, x in clean_glr_inputs},
         "drift_at_onset_plus_5_10_15s": {}}
    for name, (onset, grid, x) in drift_series.items():
        stat = glr(x, phi, q)
        g["drift_at_onset_plus_5_10_15s"][name] = [
            round(float(np.interp(onset + s, grid, stat)), 2) for s in (5.0, 10.0, 15.0)]
    print(json.dumps({"drift_m_s_per_s": args.drift, "flights": flights, "real_10hz_log": real,
                      "glr": g, "wall_time_s": round(time.perf_counter() - wall0, 1)}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
