"""Is each provider's σ honest? Normalised errors against truth, per provider.

The frontend's voting (:mod:`.selector`) trusts the σ every provider reports: an
optimistic σ votes good providers out, a pessimistic one lets a wrong provider
stay. A σ is honest when the normalised error z = err/σ is ≈ N(0, 1): about 68 %
of |err| within 1σ, 95 % within 2σ, RMS(z) ≈ 1.

:func:`sigma_calibration` does that count; :func:`provider_traces` replays a log
through the full pipeline and records, per epoch, every provider's (value, σ)
(``frame.diagnostics["frontend_providers"]``: the σ the selector used and the
estimator's model σ before the in-flight scaling), the virtual output and the
references (the simulator's ``.truth.csv`` when the log has one, and the recorded
attitude before any injection); :func:`calibrate_traces` combines both. Shared by
``benchmarks/bench_estimators.py`` and the tests. Edge code: reads files.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

#: virtual quantity -> (truth column, recorded-attitude index)
AXES = {"roll": ("roll_deg", 0), "pitch": ("pitch_deg", 1), "heading": ("yaw_deg", 2)}


def sigma_calibration(errors, sigmas) -> dict:
    """Share of |err| ≤ 1σ and ≤ 2σ, RMS of err/σ and count (same units, σ > 0)."""
    e = np.abs(np.asarray(errors, dtype=float))
    s = np.asarray(sigmas, dtype=float)
    ok = np.isfinite(e) & np.isfinite(s) & (s > 0.0)
    if not ok.any():
        return {"n": 0, "within_1sigma": None, "within_2sigma": None, "z_rms": None}
    z = e[ok] / s[ok]
    return {"n": int(ok.sum()), "within_1sigma": round(float(np.mean(z <= 1.0)), 3),
            "within_2sigma": round(float(np.mean(z <= 2.0)), 3),
            "z_rms": round(float(np.sqrt(np.mean(z * z))), 3)}


@dataclass
class Traces:
    """Per-epoch provider values/σ, virtual output and references of one replay."""

    t: List[float] = field(default_factory=list)
    #: quantity -> provider -> list of (value, σ used, model σ) or None per epoch (radians)
    providers: Dict[str, Dict[str, list]] = field(default_factory=dict)
    #: quantity -> list of (value, σ, source) or None per epoch
    output: Dict[str, list] = field(default_factory=dict)
    reference: Optional[np.ndarray] = None  # recorded attitude (t, roll, pitch, yaw) rad
    truth: Optional[dict] = None  # read_truth_csv() of the log's .truth.csv

    def add(self, snap) -> None:
        n = len(self.t)
        self.t.append(snap.time_s)
        provs = snap.diagnostics.get("frontend_providers") or {}
        front = snap.diagnostics.get("frontend") or {}
        for q in AXES:
            per = self.providers.setdefault(q, {})
            for name, est in (provs.get(q) or {}).items():
                per.setdefault(name, [None] * n)
            for name, col in per.items():
                col.append((provs.get(q) or {}).get(name))
            out = snap.values.get(q)
            info = front.get(q) or {}
            self.output.setdefault(q, []).append(
                None if out is None else (out, info.get("sigma_rad"), snap.labels.get(f"{q}_source")))


def provider_traces(log_path, injections: Sequence = (), config=None) -> Traces:
    """Replay ``log_path`` (.tlog/.bin) through the pipeline and record :class:`Traces`."""
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log

    from ..config import load_config
    from ..inject import Injection, parse_injections
    from ..chain import SampleChain
    from ..samples import AttitudeSample
    from ..truth_scoring import truth_path_for

    inj = [i if isinstance(i, Injection) else parse_injections([i])[0] for i in injections]
    ref: List[tuple] = []

    def on_reference(s):
        if isinstance(s, AttitudeSample):
            ref.append((s.time_s, s.roll_rad, s.pitch_rad, s.yaw_rad))

    chain = SampleChain(config or load_config(), inj, on_reference=on_reference)
    traces = Traces()
    source, decoder = open_log(Path(log_path)), Decoder()
    try:
        for msg, t in source:
            for sample in decoder.decode(msg, t):
                for snap in chain.push(sample):
                    traces.add(snap)
        for snap in chain.flush():
            traces.add(snap)
    finally:
        source.close()
    traces.reference = np.array(ref) if ref else None
    truth = truth_path_for(Path(log_path))
    if truth is not None:
        from ..sim.truth import read_truth_csv
        traces.truth = read_truth_csv(truth)
    return traces


def reference_deg(traces: Traces, quantity: str, use_truth: bool = True) -> np.ndarray:
    """The reference of ``quantity`` at each epoch, degrees (NaN where unknown)."""
    t = np.asarray(traces.t)
    column, index = AXES[quantity]
    if use_truth and traces.truth is not None:
        from ..sim.truth import truth_at
        return truth_at(traces.truth, t, column)
    r = traces.reference
    if r is None or len(r) < 2:
        return np.full(t.shape, np.nan)
    y = np.unwrap(r[:, 1 + index]) if quantity == "heading" else r[:, 1 + index]
    out = np.degrees(np.interp(t, r[:, 0], y))
    return np.where((t >= r[0, 0]) & (t <= r[-1, 0]), out, np.nan)


def angle_error_deg(values_rad, ref_deg) -> np.ndarray:
    """Wrapped error in degrees of radian values against a reference in degrees."""
    e = np.degrees(values_rad) - ref_deg
    return (e + 180.0) % 360.0 - 180.0


def column(entries, i: int) -> np.ndarray:
    """Field ``i`` of each (value, σ, …) entry as floats (NaN where None)."""
    return np.array([e[i] if e is not None and e[i] is not None else math.nan for e in entries],
                    dtype=float)


def calibrate_traces(traces: Traces, t_from: float = -math.inf, use_truth: bool = True) -> dict:
    """Per quantity and provider: RMS error (deg), availability and σ calibration."""
    t = np.asarray(traces.t)
    sel = t >= t_from
    out: Dict[str, dict] = {}
    for q in AXES:
        ref = reference_deg(traces, q, use_truth)[sel]
        entries = dict(traces.providers.get(q, {}))
        res = {}
        for name, col in list(entries.items()) + [("virtual", traces.output.get(q, []))]:
            v = column(col, 0)[sel]
            s = column(col, 1)[sel]
            err = angle_error_deg(v, ref)
            ok = np.isfinite(err)
            if not ok.any():
                continue
            res[name] = {"rms_deg": round(float(np.sqrt(np.mean(err[ok] ** 2))), 3),
                         "availability": round(float(np.mean(np.isfinite(v))), 3),
                         **sigma_calibration(err, np.degrees(s))}
            if name != "virtual":  # the σ before the in-flight scaling (sigma_scale.py)
                model = sigma_calibration(err, np.degrees(column(col, 2)[sel]))
                res[name].update({f"model_{k}": model[k] for k in ("within_1sigma", "within_2sigma")})
        out[q] = res
    return out
