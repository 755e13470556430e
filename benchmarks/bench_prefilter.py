"""Benchmark of the adaptive pre-filter (issue 4 targets); prints one JSON document.

    python3 benchmarks/bench_prefilter.py [--quick]

Sections:
* ``targets``: per sample rate, a 0.2 Hz component plus one vibration tone swept over
  1.5 Hz .. min(14 Hz, 0.4 fs) (43 Hz) or 1.5 Hz .. 0.4 fs; the adaptive filter runs
  until settled and the tone gains are fitted on the tail. Worst cases vs the
  targets (0.2 Hz within ±1 dB, vibration <= -15 dB, delay <= 0.39 s).
* ``figure8``: 2 Hz then 3 Hz in unit-variance noise at 43 Hz (paper Fig. 8), several
  amplitudes and seeds: how often / how fast the bandwidth follows.
* ``table1`` / ``table2``: attenuation per bank per frequency and delay per bank at
  43 Hz (like paper Tables 1-2), for the default (delay-optimal) bank and for the
  bank with the sym4 stage forced (min level 1).
* ``figure7``: paper §3.2: 2 Hz Kaiser M=25 / M=32 / M=25 + sym4 LoD 1 on white noise.
* ``pipeline_vibration``: the whole pipeline at 50 Hz with a 3 Hz vibration, EKF
  roll/pitch error and CPU per IMU sample with the pre-filter on and off.
* ``cost``: recursive fit vs direct least squares (same data, max |ΔSSE|): one
  channel streamed and batch, and per 3-axis sample streamed as the pipeline does
  (direct reference run on each axis); streaming and batch cost of the 3-axis
  filter, and of the pipeline component per sample.
  Times are CPU time of this process (``time.process_time``), so other load on the
  machine inflates them less than wall time would.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy import signal

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from companion.core import SensorCache  # noqa: E402
from companion.prefilter import AdaptivePrefilter, PrefilterConfig  # noqa: E402
from companion.prefilter.component import PrefilterComponent  # noqa: E402
from companion.prefilter.design import BankConfig, design_bank, wavelet_lowpass  # noqa: E402
from companion.prefilter.frequency import (SlidingSineFit, direct_sse,  # noqa: E402
                                           preset_frequencies)
from companion.samples import ImuSample  # noqa: E402

PAPER_FREQS = [14, 12, 10, 8.0, 6.0, 5.0, 4.5, 4.0, 3.5, 3.0, 2.5, 2.0, 1.5, 1.0, 0.6, 0.5]


def tone_gain_db(y, t, f):
    D = np.column_stack([np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t), np.ones_like(t)])
    a, b, _ = np.linalg.lstsq(D, y, rcond=None)[0]
    return 20 * math.log10(max(math.hypot(a, b), 1e-12))


def sweep(fs, quick):
    top = min(14.0, 0.4 * fs) if fs < 50 else 0.4 * fs
    fine = np.arange(1.5, min(14.0, top) + 1e-9, 0.25 if quick else 0.1)
    coarse = np.arange(15.0, top + 1e-9, 5.0 if quick else 1.0)
    freqs = np.concatenate([fine, coarse])
    t = np.arange(int(10 * fs)) / fs
    tail = slice(int(5 * fs), None)
    slow = np.sin(2 * np.pi * 0.2 * t)
    rows = []
    for fv in freqs:
        f = AdaptivePrefilter(fs)
        out = f.filter_info(slow + np.sin(2 * np.pi * fv * t))
        y, tt = out.y[tail], t[tail]
        rows.append((float(fv), tone_gain_db(y, tt, 0.2), tone_gain_db(y, tt, fv),
                     float(out.delay_s[tail].max()), float(out.bandwidth_hz[-1])))
    slow_db = [r[1] for r in rows]
    vib_db = [r[2] for r in rows]
    worst = max(rows, key=lambda r: r[2])
    bank = design_bank(fs)
    return {
        "sample_rate_hz": fs, "vibration_range_hz": [1.5, round(float(freqs[-1]), 2)],
        "tones": len(rows),
        "slow_0p2hz_gain_db_range": [round(min(slow_db), 3), round(max(slow_db), 3)],
        "worst_vibration_gain_db": round(worst[2], 2), "worst_at_hz": round(worst[0], 2),
        "tones_failing_15db": int(sum(v > -15.0 for v in vib_db)),
        "max_delay_s": round(max(r[3] for r in rows), 4),
        "mean_delay_s": round(float(np.mean([r[3] for r in rows])), 4),
        "constant_bank": {"bandwidth_hz": round(float(bank.bandwidths_hz[-1]), 3),
                          "delay_s": round(float(bank.delays_s[-1]), 4)},
        "banks": len(bank.filters),
        "targets_met": bool(max(abs(v) for v in slow_db) <= 1.0 and worst[2] <= -15.0
                            and max(r[3] for r in rows) <= 0.39),
    }


def figure8(quick):
    fs, T = 43.0, 8.0
    t = np.arange(int(2 * T * fs)) / fs
    out = {}
    for amp in (1.0, 1.5, 2.0):
        follow, times, frac = 0, [], []
        seeds = 5 if quick else 20
        for seed in range(seeds):
            rng = np.random.default_rng(seed)
            x = amp * np.where(t < T, np.sin(2 * np.pi * 2 * t), np.sin(2 * np.pi * 3 * t)) \
                + rng.normal(size=len(t))
            f = AdaptivePrefilter(fs)
            o = f.filter_info(x)
            b3 = f.bank.index_for(2.75)
            iT = int(T * fs)
            hit = np.flatnonzero(o.bank[iT:] == b3)
            if len(hit):
                times.append(hit[0] / fs)
                follow += int(hit[0] / fs <= 1.0)
            frac.append(float(np.mean(o.bank[iT + int(fs):] == b3)))
        out[f"amplitude_{amp}"] = {
            "snr_db": round(10 * math.log10(amp ** 2 / 2), 1), "runs": seeds,
            "followed_within_1s": follow,
            "median_follow_s": round(float(np.median(times)), 3) if times else None,
            "time_on_3hz_bank_after_1s": round(float(np.mean(frac)), 3)}
    return out


def tables(cfg, fs=43.0):
    bank = design_bank(fs, cfg)
    t1 = {}
    t2 = {}
    for f in bank.filters:
        key = f"{f.bandwidth_hz:.2f}"
        gains = f.response_db(PAPER_FREQS, fs)
        t1[key] = {"stop_hz": f.stop_hz, "M": f.kaiser_taps - 1, "beta": f.kaiser_beta,
                   "L": f.wavelet_level,
                   "attenuation_db": {str(p): round(float(g), 1) for p, g in zip(PAPER_FREQS, gains)}}
        t2[key] = round(f.delay_s(fs), 3)
    return t1, t2


def figure7():
    """Paper §3.2 / Figs. 6-7: 2 Hz Kaiser M=24 and M=32 vs M=24 + sym4 level 1, on
    white noise. 'sym4_dec_lo' is the paper's analysis-only stage (M=7, not linear
    phase: its group delay varies over the passband); 'sym4_L1' is ours (dec ∘ rec,
    exactly linear phase, M=14)."""
    import pywt

    fs = 43.0
    noise = np.random.default_rng(0).normal(size=200000)
    out = {}
    k25 = signal.firwin(25, 2.0, window=("kaiser", 2.0), fs=fs)
    k33 = signal.firwin(33, 2.0, window=("kaiser", 2.0), fs=fs)
    dec = np.asarray(pywt.Wavelet("sym4").dec_lo)
    dec = dec / dec.sum()
    for name, taps in (("kaiser_M24", k25), ("kaiser_M32", k33),
                       ("kaiser_M24+sym4_dec_lo", np.convolve(k25, dec)),
                       ("kaiser_M24+sym4_L1", np.convolve(k25, wavelet_lowpass(1)))):
        _, h = signal.freqz(taps, worN=[5.0, 8.0, 12.0], fs=fs)
        _, gd = signal.group_delay((taps, [1.0]), w=np.linspace(0.01, 1.5, 50), fs=fs)
        y = signal.lfilter(taps, 1.0, noise)
        out[name] = {"M": len(taps) - 1,
                     "dc_delay_s": round(float(np.sum(np.arange(len(taps)) * taps) / taps.sum() / fs), 4),
                     "group_delay_spread_0_1p5hz_s": round(float((gd.max() - gd.min()) / fs), 5),
                     "noise_std": round(float(np.std(y)), 4),
                     "gain_db_5_8_12hz": [round(float(20 * np.log10(abs(v))), 1) for v in h]}
    return out


def fit_cost(fs, n):
    """Recursive fit (stream: one sample per call; batch: one call) vs the direct
    per-window least squares of eqs. (1)-(8), on the same data."""
    N = int(round(fs))
    presets = preset_frequencies(fs)
    rng = np.random.default_rng(1)
    x = -9.81 + np.sin(2 * np.pi * 3 * np.arange(n) / fs) + rng.normal(0, 0.5, n)
    t0 = time.process_time()
    ref = direct_sse(x, fs, presets, N)
    t_direct = (time.process_time() - t0) / (n - N + 1)
    # vectorised direct baseline: all windows at once, normal equations in numpy
    t0 = time.process_time()
    win = np.lib.stride_tricks.sliding_window_view(x, N)
    tt = np.arange(N) / fs
    vec = []
    for f in presets:
        D = np.column_stack([np.cos(2 * np.pi * f * tt), np.sin(2 * np.pi * f * tt), np.ones(N)])
        theta = np.linalg.solve(D.T @ D, D.T @ win.T)
        vec.append(np.sum((win.T - D @ theta) ** 2, axis=0))
    t_vec = (time.process_time() - t0) / (n - N + 1)
    fit = SlidingSineFit(fs, presets, N)
    t0 = time.process_time()
    fit.update(x[:, None])
    t_rec_batch = (time.process_time() - t0) / n
    fit = SlidingSineFit(fs, presets, N)
    t0 = time.process_time()
    parts = [fit.update(x[i:i + 1, None]).sse for i in range(n)]
    t_rec_stream = (time.process_time() - t0) / n
    rec = np.concatenate(parts)[N - 1:, 0, :]
    return {"sample_rate_hz": fs, "fit_presets": len(presets), "fit_window": N,
            "direct_lstsq_us_per_sample": round(t_direct * 1e6, 1),
            "direct_vectorised_us_per_sample": round(t_vec * 1e6, 2),
            "recursive_batch_us_per_sample": round(t_rec_batch * 1e6, 2),
            "recursive_stream_us_per_sample": round(t_rec_stream * 1e6, 1),
            "speedup_stream_vs_direct": round(t_direct / t_rec_stream, 1),
            "speedup_batch_vs_direct": round(t_direct / t_rec_batch, 1),
            "speedup_batch_vs_vectorised_direct": round(t_vec / t_rec_batch, 2),
            "max_abs_sse_difference": float(np.max(np.abs(rec - ref[N - 1:]))),
            "max_abs_sse_difference_vectorised": float(np.max(np.abs(np.array(vec).T - ref[N - 1:]))),
            "same_dominant_choice": bool(np.array_equal(np.argmin(rec, 1), np.argmin(ref[N - 1:], 1)))}


def fit_cost_3axis(fs, n):
    """Per 3-axis sample, as the pipeline streams it (one call per IMU sample, three
    channels): the recursive fit vs the direct reference run on each axis."""
    N = int(round(fs))
    presets = preset_frequencies(fs)
    X = np.random.default_rng(3).normal(size=(n, 3))
    t0 = time.process_time()
    ref = [direct_sse(X[:, c], fs, presets, N) for c in range(3)]
    t_direct = (time.process_time() - t0) / (n - N + 1)
    fit = SlidingSineFit(fs, presets, N, channels=3)
    t0 = time.process_time()
    parts = [fit.update(X[i:i + 1]).sse for i in range(n)]
    t_stream = (time.process_time() - t0) / n
    rec = np.concatenate(parts)
    diff = max(float(np.max(np.abs(rec[N - 1:, c, :] - ref[c][N - 1:]))) for c in range(3))
    return {"sample_rate_hz": fs, "direct_lstsq_us_per_3axis_sample": round(t_direct * 1e6, 1),
            "recursive_stream_us_per_3axis_sample": round(t_stream * 1e6, 1),
            "speedup_stream_3axis_vs_direct": round(t_direct / t_stream, 1),
            "max_abs_sse_difference": diff}


def cost(quick):
    rng = np.random.default_rng(2)
    out = {"fit_43hz": fit_cost(43.0, 600 if quick else 1500),
           "fit_200hz": fit_cost(200.0, 500 if quick else 1000),
           "fit_3axis_43hz": fit_cost_3axis(43.0, 400 if quick else 800),
           "fit_3axis_200hz": fit_cost_3axis(200.0, 400 if quick else 600)}
    # 3-axis filter, streaming (one sample per call) and batch
    for fsx in (43.0, 200.0):
        m = 1000 if quick else 4000
        X = rng.normal(size=(m, 3))
        f = AdaptivePrefilter(fsx, channels=3)
        t0 = time.process_time()
        for i in range(m):
            f.filter(X[i:i + 1])
        stream = (time.process_time() - t0) / m
        f = AdaptivePrefilter(fsx, channels=3)
        t0 = time.process_time()
        f.filter(X)
        batch = (time.process_time() - t0) / m
        # the pipeline component (accel adaptive + gyro constant) per ImuSample
        comp, cache = PrefilterComponent(PrefilterConfig()), SensorCache()
        samples = [ImuSample(time_s=i / fsx, log_time_s=i / fsx,
                             specific_force_m_s2=tuple(X[i]), gyro_rad_s=tuple(X[i] * 0.1))
                   for i in range(m)]
        for s in samples[:100]:  # rate estimate + one-off design
            comp.observe(s, cache)
        t0 = time.process_time()
        for s in samples[100:]:
            comp.observe(s, cache)
        comp_cost = (time.process_time() - t0) / (m - 100)
        out[f"filter_3axis_{int(fsx)}hz"] = {
            "stream_us_per_sample": round(stream * 1e6, 1),
            "batch_us_per_sample": round(batch * 1e6, 2),
            "component_us_per_imu_sample": round(comp_cost * 1e6, 1),
            "component_cpu_fraction_at_rate": round(comp_cost * fsx, 4)}
    return out


def pipeline_vibration(quick):
    """Whole pipeline (build_core) on a level-flight IMU at 50 Hz with a 3 Hz, 2 m/s²
    vibration on accel x (1 m/s² on y) from t = 30 s: EKF roll/pitch error (truth is
    level) and CPU per IMU sample, with and without the pre-filter."""
    from companion.config import config_from_mapping
    from companion.pipeline import build_core

    fs, T = 50.0, (60.0 if quick else 120.0)
    design_bank(fs, PrefilterConfig().bank_config())  # one-off design, cached: not timed
    out = {}
    for enabled in (False, True):
        core = build_core(config_from_mapping({"prefilter": {"enabled": enabled}}))
        rng = np.random.default_rng(0)
        rows = []
        t0 = time.process_time()
        for i in range(int(T * fs)):
            t = 10.0 + i / fs
            vib = 2.0 * math.sin(2 * math.pi * 3.0 * t) if t > 40.0 else 0.0
            snap = core.push(ImuSample(
                time_s=t, log_time_s=t,
                specific_force_m_s2=(vib + rng.normal(0, 0.05), 0.5 * vib + rng.normal(0, 0.05),
                                     -9.81 + rng.normal(0, 0.05)),
                gyro_rad_s=tuple(rng.normal(0, 0.002, 3))))
            if snap is not None:
                rows.append((t, snap.values.get("ekf_roll"), snap.values.get("ekf_pitch"),
                             snap.values.get("accel_bandwidth"), snap.values.get("accel_delay")))
        cpu = (time.process_time() - t0) / (T * fs)

        def rms(sel, k):
            v = [math.degrees(r[k]) for r in rows if sel(r[0]) and r[k] is not None]
            return round(float(np.sqrt(np.mean(np.square(v)))), 4) if v else None

        calm, shaken = (lambda t: 20 < t < 40), (lambda t: t > 45)
        out["prefilter_on" if enabled else "prefilter_off"] = {
            "ekf_roll_rms_deg_calm": rms(calm, 1), "ekf_pitch_rms_deg_calm": rms(calm, 2),
            "ekf_roll_rms_deg_vibrating": rms(shaken, 1), "ekf_pitch_rms_deg_vibrating": rms(shaken, 2),
            "accel_bandwidth_hz_end": rows[-1][3], "accel_delay_s_end": rows[-1][4],
            "pipeline_cpu_us_per_imu_sample": round(cpu * 1e6, 1)}
    on, off = out["prefilter_on"], out["prefilter_off"]
    out["pipeline_cost_ratio_on_vs_off"] = round(on["pipeline_cpu_us_per_imu_sample"]
                                                 / off["pipeline_cpu_us_per_imu_sample"], 2)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer tones, seeds and samples")
    args = ap.parse_args(argv)
    result = {}
    design = {}
    for fs in (43.0, 50.0, 100.0, 200.0, 400.0):
        t0 = time.process_time()
        bank = design_bank(fs)
        design[str(fs)] = {"design_s": round(time.process_time() - t0, 2),
                           "banks": len(bank.filters),
                           "max_delay_s": round(float(bank.delays_s.max()), 4),
                           "wavelet_levels": sorted({f.wavelet_level for f in bank.filters})}
    result["design"] = design
    result["targets"] = [sweep(fs, args.quick) for fs in (43.0, 100.0, 200.0)]
    result["figure8"] = figure8(args.quick)
    t1, t2 = tables(BankConfig())
    w1, w2 = tables(BankConfig(min_wavelet_level=1))
    result["table1"], result["table2"] = t1, t2
    result["table1_sym4_forced"], result["table2_sym4_forced"] = w1, w2
    result["figure7"] = figure7()
    result["cost"] = cost(args.quick)
    result["pipeline_vibration"] = pipeline_vibration(args.quick)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
