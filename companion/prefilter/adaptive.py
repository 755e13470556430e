"""Adaptive variable-bandwidth pre-filter (thesis ch. 4 Fig. 3; ch. 8 §8.2-8.3).

Per sample: (1) fit sinusoids at every preset over the last 1 s (eqs. 1-8, recursive,
:mod:`.frequency`); (2) periodicity decision — an F-test of the best fit against the
residual, Bonferroni-corrected over the presets, plus a minimum amplitude, with
hysteresis (entered at ``false_alarm``, kept while ``hold_false_alarm`` holds); (3) the
dominant frequency selects the widest bank that still attenuates it by >= 15 dB
(Table 1 rule, :meth:`FilterBank.index_for`); without periodic vibration the
constant-bandwidth bank is used, the same one the gyros get (§3.4), so both sensors
mostly have the same delay.

Switching without steps: every bank runs all the time on the same input (a bank's
output is always settled), and a switch cross-fades the old bank's output into the
new one over ``fade_s``. During the fade the output is ``w y_new + (1-w) y_old``;
both have unit DC gain, so its DC group delay is exactly ``w d_new + (1-w) d_old`` —
that is the delay reported per sample. A new switch waits for the fade to finish.

The filters start from the first sample as if the signal had been constant before
(steady-state start: no start-up transient). A non-finite sample outputs NaN and
resets everything; the next finite sample starts afresh.

Streaming and batch are the same code: ``filter`` continues the stream on each call
and the result does not depend on how the stream is cut into calls (the frequency
fit is bit-identical; the FIR outputs agree to rounding).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy import stats

from . import compiled
from .config import PrefilterConfig
from .design import FilterBank, design_bank
from .frequency import SlidingSineFit, preset_frequencies


@dataclass
class PrefilterOutput:
    """Filtered samples and, per sample, what was applied."""

    y: np.ndarray  # same shape as the input
    bandwidth_hz: np.ndarray  # (n,) -3 dB bandwidth in force (NaN on reset samples)
    delay_s: np.ndarray  # (n,) exact DC group delay of the output sample
    bank: np.ndarray  # (n,) index of the bank fading in (-1 on reset samples)
    dominant_hz: np.ndarray  # (n,) dominant frequency behind the choice, NaN if none
    periodic: np.ndarray  # (n,) bool: variable bandwidth in force (periodic vibration)


class AdaptivePrefilter:
    """Streaming variable-bandwidth pre-filter for ``channels`` signals sharing one
    bandwidth (e.g. the three accelerometer axes).

    ``filter(x)`` takes a 1-D array (one channel) or (n, channels) and returns the
    same shape. ``bandwidth_hz`` / ``delay_s`` are the values in force after the last
    sample. ``adaptive=False`` gives the constant-bandwidth path (gyros).
    """

    def __init__(self, sample_rate_hz: float, config: PrefilterConfig = PrefilterConfig(),
                 channels: int = 1, *, adaptive: bool = True, min_amplitude: float = 0.0):
        if not (sample_rate_hz > 0 and math.isfinite(sample_rate_hz)):
            raise ValueError(f"sample rate must be positive, got {sample_rate_hz!r}")
        self.fs = float(sample_rate_hz)
        self.config = config
        self.channels = int(channels)
        self.adaptive = adaptive
        self.min_amplitude = float(min_amplitude)
        self.passthrough = self.fs < config.min_rate_hz
        self.bank: Optional[FilterBank] = None
        if not self.passthrough:
            self.bank = design_bank(self.fs, config.bank_config())
            self._const = self.bank.constant_index
            taps = self.bank.taps_matrix()
            if not adaptive:  # only the constant bank is ever used
                taps = taps[self._const:, : len(self.bank.filters[self._const].taps)]
            self._L = taps.shape[1]
            self._taps_rev = np.ascontiguousarray(taps[:, ::-1].T)  # (L, K)
            self._delay = np.array([f.delay_samples for f in self.bank.filters])
            self._bw = self.bank.bandwidths_hz
            self._delay_list, self._bw_list = self._delay.tolist(), self._bw.tolist()
            self._edges = self.bank.stop_edges_hz
            self._n_fade = max(1, int(round(config.fade_s * self.fs)))
            if adaptive:
                self.presets_hz = preset_frequencies(self.fs, config.preset_step_hz,
                                                     config.min_preset_hz, config.max_preset_hz)
                self.window = max(4, int(round(config.window_s * self.fs)))
                self._fit = SlidingSineFit(self.fs, self.presets_hz, self.window, self.channels,
                                           detrend=config.detrend)
                p = len(self.presets_hz)
                self._dof = self.window - (4 if config.detrend else 3)  # residual dof
                self._f_crit = float(stats.f.isf(config.false_alarm / p, 2, self._dof))
                self._f_hold = min(self._f_crit, float(
                    stats.f.isf(config.hold_false_alarm / p, 2, self._dof)))
                self._chan = np.arange(self.channels)[None, :]
                # lower edge of each preset's cell (the true frequency is at least
                # this) -> the widest bank attenuating it >= stop_db (Table 1 rule)
                lower = self.presets_hz - config.preset_step_hz / 2.0
                self._bank_of_preset = np.maximum(
                    np.searchsorted(self._edges, lower, side="right") - 1, 0)
                self._bank_list = self._bank_of_preset.tolist()
                self._preset_list = self.presets_hz.tolist()
        self.resets = 0
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget everything (the next sample starts a fresh, steady-state stream)."""
        self._hist: Optional[np.ndarray] = None  # (2L, C) doubled ring of past inputs
        self._y1: Optional[np.ndarray] = None  # (C, K) every bank's output, compiled path
        if self.adaptive and not self.passthrough:
            self._fit.reset()
        k = 0 if (self.passthrough or not self.adaptive) else self._const
        self._cur = self._old = k
        self._fade_pos = getattr(self, "_n_fade", 1)
        self._weight = 1.0
        self._set_floor(np.full(self.channels, self.min_amplitude))

    def _set_floor(self, floor: np.ndarray) -> None:
        self._amp_floor2 = floor * floor  # compared with A² + B²
        self._amp_floor2_list = self._amp_floor2.tolist()

    @property
    def constant_delay_s(self) -> float:
        if self.passthrough:
            return 0.0
        return float(self._delay[self._const]) / self.fs

    @property
    def constant_bandwidth_hz(self) -> float:
        return self.fs / 2.0 if self.passthrough else float(self._bw[self._const])

    @property
    def delay_s(self) -> float:
        """Exact group delay in force after the last sample."""
        if self.passthrough:
            return 0.0
        if not self.adaptive:
            return self.constant_delay_s
        w = self._weight
        return float(w * self._delay[self._cur] + (1.0 - w) * self._delay[self._old]) / self.fs

    @property
    def bandwidth_hz(self) -> float:
        """-3 dB bandwidth in force after the last sample (the incoming bank from the
        middle of a cross-fade on)."""
        if self.passthrough:
            return self.fs / 2.0
        if not self.adaptive:
            return self.constant_bandwidth_hz
        k = self._cur if self._weight >= 0.5 else self._old
        return float(self._bw[k])

    # ------------------------------------------------------------------ API
    def filter(self, x) -> np.ndarray:
        """Filter consecutive samples, continuing the stream; same shape as ``x``."""
        return self.filter_info(x).y

    def filter_info(self, x) -> PrefilterOutput:
        x = np.asarray(x, dtype=float)
        shape = x.shape
        X = x.reshape(-1, self.channels) if x.ndim <= 1 else x
        if X.ndim != 2 or X.shape[1] != self.channels:
            raise ValueError(f"expected (n,) or (n, {self.channels}) samples, got {shape}")
        n = len(X)
        bad = ~np.isfinite(X).all(axis=1)
        out = PrefilterOutput(y=np.empty_like(X), bandwidth_hz=np.empty(n), delay_s=np.empty(n),
                              bank=np.empty(n, dtype=np.intp), dominant_hz=np.empty(n),
                              periodic=np.empty(n, dtype=bool))
        if n == 0:
            out.y = out.y.reshape(shape)
            return out
        if bad.any():  # reset samples: NaN out, no bank
            out.y[bad] = np.nan
            out.bandwidth_hz[bad] = out.delay_s[bad] = out.dominant_hz[bad] = np.nan
            out.bank[bad] = -1
            out.periodic[bad] = False
        else:
            self._run(X, out, 0)
            out.y = out.y.reshape(shape)
            return out
        start = 0
        for stop in list(np.flatnonzero(bad)) + [n]:
            if stop > start:
                self._run(X[start:stop], out, start)
            if stop < n:  # a non-finite sample: NaN out, clean reset
                self.resets += 1
                self.reset()
            start = stop + 1
        out.y = out.y.reshape(shape)
        return out

    def filter_one(self, x):
        """One finite sample (C values) through the compiled per-sample path (the live
        service's, :mod:`.kernels`): the outputs of ``filter_info`` on that one sample
        (the sine fit and its decisions the same IEEE operations, the FIR summed in tap
        order), as Python values: (y list, delay_s, bandwidth_hz, bank, dominant_hz,
        periodic). Samples the kernels do not cover (the first one, a drift-guard
        restart of the fit, a fit still filling its window) and every sample until the
        kernels are loaded (:mod:`.compiled`) take ``filter_info``."""
        fit = self._fit if self.adaptive and not self.passthrough else None
        if (self.passthrough or self._hist is None or not compiled.ready()
                or (fit is not None and not fit.steady())):
            o = self.filter_info(np.asarray(x, dtype=float).reshape(1, self.channels))
            return (o.y[0].tolist(), float(o.delay_s[0]), float(o.bandwidth_hz[0]), int(o.bank[0]),
                    float(o.dominant_hz[0]), bool(o.periodic[0]))
        fir_step = compiled.kernels.fir_step
        xa = np.array(x, dtype=float)
        if self._y1 is None:
            self._y1 = np.empty((self.channels, self._taps_rev.shape[1]))
        Y = self._y1
        self._pos = fir_step(self._hist, self._pos, xa, self._taps_rev, Y)
        if fit is None:
            return (Y[:, 0].tolist(), self.constant_delay_s, self.constant_bandwidth_hz,
                    self._const, math.nan, False)
        t, loose, held, dom = fit.step_decision(
            xa, self._amp_floor2, float(self._dof), self._f_crit * 2.0, self._f_hold * 2.0,
            self._bank_of_preset, self.presets_hz, self._const)
        c, o, w = self._schedule1(t, loose, held)
        y_c = Y[:, c].tolist()
        if w != 1.0:
            y_o = Y[:, o].tolist()
            y_c = [w * a + (1.0 - w) * b for a, b in zip(y_c, y_o)]
        delay = (w * self._delay_list[c] + (1.0 - w) * self._delay_list[o]) / self.fs
        bw = self._bw_list[c] if w >= 0.5 else self._bw_list[o]
        variable = c != self._const
        return y_c, delay, bw, c, (float(dom) if variable else math.nan), variable

    def _schedule1(self, t: int, loose: int, held: bool):
        """:meth:`_schedule` for one sample with Python scalars: (cur, old, weight)."""
        cur, old, pos = self._cur, self._old, self._fade_pos
        if t == self._const and cur != self._const and held:
            t = max(cur, loose)
        if pos >= self._n_fade and t != cur:
            old, cur, pos = cur, t, 0
        if pos < self._n_fade:
            pos += 1
        self._cur, self._old, self._fade_pos = cur, old, pos
        self._weight = pos / self._n_fade
        return cur, old, self._weight

    # ------------------------------------------------------------------ core
    def _run(self, X: np.ndarray, out: PrefilterOutput, at: int) -> None:
        n = len(X)
        sl = slice(at, at + n)
        if self.passthrough:
            out.y[sl] = X
            out.bandwidth_hz[sl] = self.fs / 2.0
            out.delay_s[sl] = 0.0
            out.bank[sl] = 0
            out.dominant_hz[sl] = np.nan
            out.periodic[sl] = False
            return
        Y = self._fir(X)  # (n, C, K): every bank, in parallel
        if not self.adaptive:
            out.y[sl] = Y[:, :, 0]
            out.bandwidth_hz[sl] = self.constant_bandwidth_hz
            out.delay_s[sl] = self.constant_delay_s
            out.bank[sl] = self._const
            out.dominant_hz[sl] = np.nan
            out.periodic[sl] = False
            return
        target, dominant, periodic = self._targets(X)
        cur, old, weight = self._schedule(target)
        if n == 1:  # same IEEE operations with Python scalars: no per-call array overhead
            c, o, w = int(cur[0]), int(old[0]), float(weight[0])
            y_c = Y[0, :, c]
            out.y[at] = y_c if w == 1.0 else w * y_c + (1.0 - w) * Y[0, :, o]
            out.delay_s[at] = (w * self._delay_list[c] + (1.0 - w) * self._delay_list[o]) / self.fs
            out.bandwidth_hz[at] = self._bw_list[c] if w >= 0.5 else self._bw_list[o]
            out.bank[at] = c
            variable = c != self._const
            out.dominant_hz[at] = float(dominant[0]) if variable else math.nan
            out.periodic[at] = variable
            return
        rows = np.arange(n)
        y_new = Y[rows, :, cur]
        y_old = Y[rows, :, old]
        out.y[sl] = weight[:, None] * y_new + (1.0 - weight[:, None]) * y_old
        out.delay_s[sl] = (weight * self._delay[cur] + (1.0 - weight) * self._delay[old]) / self.fs
        out.bandwidth_hz[sl] = np.where(weight >= 0.5, self._bw[cur], self._bw[old])
        out.bank[sl] = cur
        variable = cur != self._const
        out.dominant_hz[sl] = np.where(variable, dominant, np.nan)
        out.periodic[sl] = variable

    def _fir(self, X: np.ndarray) -> np.ndarray:
        """All banks on ``X``. The input history is a doubled ring buffer so a single
        sample costs one (C, L) @ (L, K) product and no copying."""
        L, n = self._L, len(X)
        if self._hist is None:  # steady-state start: as if X[0] had always been there
            self._hist = np.repeat(X[:1], 2 * L, axis=0)
            self._pos = 0
            # rounding-level "vibrations" of a constant signal never count
            self._set_floor(np.maximum(self.min_amplitude, 1e-9 * (1.0 + np.abs(X[0]))))
        if n == 1:
            p = self._pos
            self._hist[p] = self._hist[p + L] = X[0]
            self._pos = p = (p + 1) % L
            return (self._hist[p:p + L].T @ self._taps_rev)[None]
        p = self._pos
        ext = np.concatenate([self._hist[p + 1:p + L], X])  # last L-1 inputs, then X
        self._hist[:L] = self._hist[L:] = ext[-L:]
        self._pos = 0
        windows = sliding_window_view(ext, L, axis=0)  # (n, C, L)
        return windows @ self._taps_rev

    def _targets(self, X: np.ndarray):
        """Bank wanted at each sample: narrowest over the periodic channels (so every
        channel's dominant vibration is attenuated >= stop_db), else constant."""
        fit = self._fit.update(X)
        n = len(X)
        if n == 1:
            return self._targets1(fit)
        r = np.arange(n)[:, None]
        c = self._chan
        best = np.argmin(fit.sse, axis=2)  # (n, C): lowest SSE preset, eq. (8)
        sse_min = fit.sse[r, c, best]
        excess = fit.sse_base - sse_min  # what the sinusoid explains beyond the baseline
        a, b = fit.A[r, c, best], fit.B[r, c, best]
        amp2 = a * a + b * b
        # F-test (2 and N-3, or N-4 with the trend, dof): explained vs residual
        # variance, i.e. "fit quality well above noise"; written without division
        # so that a perfect fit stays finite.
        lhs = excess * self._dof
        usable = fit.valid[:, None] & (excess > 0.0) & (amp2 >= self._amp_floor2)
        enter = usable & (lhs > (self._f_crit * 2.0) * sse_min)
        hold = usable & (lhs > (self._f_hold * 2.0) * sse_min)  # hysteresis
        freq = self.presets_hz[best]  # (n, C)
        bank = self._bank_of_preset[best]
        target = np.where(enter, bank, self._const).min(axis=1)
        loose = np.where(hold, bank, self._const).min(axis=1)
        any_hold = hold.any(axis=1)
        strict = enter.any(axis=1)
        dominant = np.where(np.where(strict[:, None], enter, hold), freq, np.inf).min(axis=1)
        dominant[~any_hold] = np.nan
        return (target, loose, any_hold), dominant, any_hold

    def _targets1(self, fit):
        """``_targets`` for one sample with Python floats (same IEEE operations in the
        same order, so the same decisions): numpy overhead dominates on 3 values."""
        sse = fit.sse[0]
        best = sse.argmin(axis=1).tolist()
        base = fit.sse_base[0].tolist()
        A, B = fit.A[0], fit.B[0]
        valid = bool(fit.valid[0])
        const = self._const
        t = loose = const
        dom_enter = dom_hold = math.inf
        held = False
        f_enter, f_hold = self._f_crit * 2.0, self._f_hold * 2.0
        for ch in range(self.channels):
            i = best[ch]
            smin = float(sse[ch, i])
            ex = base[ch] - smin
            a, b = float(A[ch, i]), float(B[ch, i])
            if not (valid and ex > 0.0 and a * a + b * b >= self._amp_floor2_list[ch]):
                continue
            lhs = ex * self._dof
            if lhs > f_enter * smin:
                t = min(t, self._bank_list[i])
                dom_enter = min(dom_enter, self._preset_list[i])
            if lhs > f_hold * smin:
                held = True
                loose = min(loose, self._bank_list[i])
                dom_hold = min(dom_hold, self._preset_list[i])
        dom = dom_enter if dom_enter < math.inf else (dom_hold if held else math.nan)
        return (np.array([t]), np.array([loose]), np.array([held])), np.array([dom]), np.array([held])

    def _schedule(self, targets):
        """Cross-fade state machine over the block (scalar work per sample only).

        Only the strict periodicity test can narrow the bandwidth; while variable
        bandwidth is in force, the looser test keeps the current bank or widens it
        (hysteresis against flicker near the threshold, without letting a noise-only
        channel pull the bandwidth narrower)."""
        n_fade, const = self._n_fade, self._const
        cur, old, pos = self._cur, self._old, self._fade_pos
        target, loose, any_hold = targets
        n = len(target)
        cur_a = np.empty(n, dtype=np.intp)
        old_a = np.empty(n, dtype=np.intp)
        pos_a = np.empty(n)
        tl, ll, hl = target.tolist(), loose.tolist(), any_hold.tolist()
        for j in range(n):
            t = tl[j]
            if t == const and cur != const and hl[j]:
                # loose evidence only: keep the bank, or widen it when every loosely
                # periodic axis points wider; never narrow it
                t = max(cur, ll[j])
            if pos >= n_fade and t != cur:
                old, cur, pos = cur, t, 0
            if pos < n_fade:
                pos += 1
            cur_a[j], old_a[j], pos_a[j] = cur, old, pos
        self._cur, self._old, self._fade_pos = cur, old, pos
        weight = pos_a / n_fade
        self._weight = float(weight[-1]) if n else self._weight
        return cur_a, old_a, weight
