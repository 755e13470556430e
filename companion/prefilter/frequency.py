"""Dominant-frequency estimation by sinusoid fitting over a sliding window (ch. 4 §2.1-2.2).

For every preset frequency f_i the window x_n (eq. 1) is fitted with
``A cos ωt + B sin ωt + C`` (eq. 2) by least squares (eqs. 3-6); the preset with the
lowest SSE (eq. 8) is the dominant frequency. The direct form costs O(N) per preset
per sample. Here each new sample costs O(presets):

* the model space {cos ωt, sin ωt, 1} is invariant to a shift of the time origin,
  so the fit and its SSE do not depend on it; we use time *relative to the window
  start*, t_m = m / fs. Then ``G = D(ω)^T D(ω)`` (eq. 6) is the same matrix for every
  window and is inverted once per preset;
* the right-hand side ``D^T x = [Re W, Im W, Σx]`` with ``W = Σ_m x_m e^{jωm/fs}`` and
  the energy Σx² are sliding sums, kept as running sums ``Q(j)`` so that
  ``W(j) = e^{-jω(j-N+1-a)} (Q(j) - Q(j-N))``;
* SSE = Σx² - b^T G^{-1} b (normal equations), so eq. 7 is never evaluated.

Drift guard: the running sums restart exactly every ``restart`` samples (segments
anchored at absolute sample indices since reset, with phases relative to the
segment anchor), so rounding never accumulates beyond one segment. Every operation
is element-wise or a sequential ``cumsum`` continued from carried state, so the
result is bit-identical however the stream is cut into chunks.

``direct_sse`` is the literal eqs. (1)-(8) reference (absolute times, ``lstsq``) the
tests compare against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def preset_frequencies(fs: float, step_hz: float = 0.5, min_hz: float = 0.5,
                       max_hz: float = 20.0) -> np.ndarray:
    """Preset grid (§2.2): ``min_hz, min_hz + step, ...`` up to min(max_hz, 0.45 fs).

    A 1 s window resolves about 1 Hz, so a 0.5 Hz step (the paper's) keeps every
    frequency within a quarter cycle per window of a preset.
    """
    top = min(max_hz, 0.45 * fs)
    n = int(np.floor((top - min_hz) / step_hz + 1e-9)) + 1
    return min_hz + step_hz * np.arange(max(n, 1))


@dataclass
class FitResult:
    """Per sample (rows), preset and channel: SSE, the fit, the SSE of the baseline
    model without the sinusoid, and whether the window was full."""

    sse: np.ndarray  # (n, C, P) SSE of every preset (eq. 8)
    sse_base: np.ndarray  # (n, C) SSE of the baseline: mean (eq. 2 without ω), or mean + trend
    A: np.ndarray  # (n, C, P) fitted cosine amplitude (relative time)
    B: np.ndarray  # (n, C, P) fitted sine amplitude; sqrt(A² + B²) is origin-free
    valid: np.ndarray  # (n,) bool: a full window was available


class SlidingSineFit:
    """Recursive least-squares sinusoid fits of C channels over an N-sample window.

    ``detrend=True`` adds a linear term to eq. (2), ``A cos ωt + B sin ωt + C + D t``,
    and the baseline becomes "mean + trend": a slow manoeuvre (a ramp over the 1 s
    window) is then not mistaken for a half-cycle 0.5 Hz vibration. ``False`` is the
    paper's model exactly.
    """

    def __init__(self, fs: float, presets_hz: np.ndarray, window: int, channels: int = 1,
                 restart: int = 0, detrend: bool = False):
        self.fs = float(fs)
        self.presets_hz = np.asarray(presets_hz, dtype=float)
        self.N = int(window)
        self.C = int(channels)
        self.R = int(restart) if restart > 0 else 4 * self.N
        self.detrend = bool(detrend)
        P = len(self.presets_hz)
        omega = 2.0 * np.pi * self.presets_hz / self.fs  # rad per sample
        # columns: presets, ω = 0 (Σx), energy (Σx²), trend (Σ x (n - a))
        self._omega = np.concatenate([omega, [0.0, 0.0, 0.0]])
        self._col_dc, self._col_sq, self._col_tr = P, P + 1, P + 2
        m = np.arange(-(self.N - 1), self.R)
        self._phase = np.exp(1j * np.outer(m, self._omega))  # (N-1+R, P+3)
        # per-sample multipliers of x: the phase, 1 for Σx, n - a for the trend column
        # (the energy column is overwritten with x²)
        self._phase_conj = np.conj(self._phase)
        self._mult = self._phase.copy()
        self._mult[:, P + 2] = m.astype(float)
        # G = D^T D with relative, centred times (eq. 6): identical for every window
        t = np.arange(self.N)
        tc = t - (self.N - 1) / 2.0
        cols = [np.cos(np.outer(t, omega)), np.sin(np.outer(t, omega)),
                np.ones((self.N, P))]
        if self.detrend:
            cols.append(np.repeat(tc[:, None], P, axis=1))
        D = np.stack(cols, axis=-1)  # (N, P, q)
        G = np.einsum("npi,npj->pij", D, D)
        Gi = np.linalg.inv(G)
        self._q = D.shape[-1]
        # (q, q, 1, C, P), repeated over channels so the product has no inner broadcast
        self._gi = np.ascontiguousarray(np.broadcast_to(
            Gi.transpose(1, 2, 0)[:, :, None, None, :], (self._q, self._q, 1, self.C, P)))
        self._tc2 = float(np.sum(tc * tc))
        self._gi4 = None  # G⁻¹ as (q, q, C, P) for the compiled step
        self.reset()

    def reset(self) -> None:
        self.k = 0  # samples since reset (absolute index of the next sample)
        self._ref = None  # per-channel offset, reduces cancellation in Σx²
        self._raw = np.zeros((self.N - 1, self.C))  # last N-1 offset samples
        self._Q = np.zeros((self.N, self.C, len(self._omega)), dtype=complex)  # Q(k-N..k-1)
        self._qpos = 0  # ring start: self._Q[_qpos] holds Q(k-N) (single-sample path)
        self._rpos = 0  # ring start of self._raw
        self._col = np.ones((1, len(self._omega), 1))

    def _ordered(self):
        if self._qpos:
            self._Q = np.roll(self._Q, -self._qpos, axis=0)
            self._qpos = 0
        if self._rpos:
            self._raw = np.roll(self._raw, -self._rpos, axis=0)
            self._rpos = 0

    def _terms(self, v: np.ndarray, r0: int, r1: int) -> np.ndarray:
        """Summands of every running sum for samples ``v`` (m, C) at table rows
        r0..r1-1 (row = index - anchor + N - 1). Same arithmetic on both paths."""
        vals = v[:, :, None] * self._mult[r0:r1, None, :]  # (m, C, P+3): long axis inner
        vals[:, :, self._col_sq] = v * v
        return vals

    def _update_one(self, xr: np.ndarray):
        """One sample inside a running segment: O(presets), same arithmetic as the
        block path (so the result is bit-identical)."""
        N, k = self.N, self.k
        a = (k // self.R) * self.R
        r = k - a + N - 1
        q_new = self._Q[(self._qpos - 1) % N][None] + self._terms(xr[None, :], r, r + 1)
        W = self._phase_conj[k - a: k - a + 1, None, :] * (q_new - self._Q[self._qpos][None])
        self._Q[self._qpos] = q_new[0]
        self._qpos = (self._qpos + 1) % N
        if N > 1:
            self._raw[self._rpos] = xr
            self._rpos = (self._rpos + 1) % (N - 1)
        self.k = k + 1
        return self._finish(W, k - a, k, 1)

    def steady(self) -> bool:
        """The next single sample falls inside a running segment (the ``_update_one``
        case, which :meth:`step_decision` compiles)."""
        return self._ref is not None and self.k % self.R != 0 and self.k >= self.N

    def step_decision(self, x: np.ndarray, floor2, dof: float, f_enter: float, f_hold: float,
                      bank_of_preset, presets, const: int):
        """One sample (C,) through the compiled :func:`.kernels.sine_fit_step` (only when
        :meth:`steady`): the same fit as :meth:`update` and the bank decision of
        ``AdaptivePrefilter._targets1`` taken on it, as (target, loose, held, dominant_hz)."""
        from . import compiled

        sine_fit_step = compiled.kernels.sine_fit_step
        if self._gi4 is None:
            self._gi4 = np.ascontiguousarray(self._gi[:, :, 0])
        xr = x - self._ref
        k = self.k
        self._qpos, self._rpos, t, loose, held, dom = sine_fit_step(
            xr, k, self.R, self.N, self._Q, self._qpos, self._raw, self._rpos, self._mult,
            self._phase_conj, self._gi4, self._col_dc, self._col_sq, self._col_tr, self.detrend,
            self._tc2, floor2, k >= self.N - 1, dof, f_enter, f_hold, bank_of_preset, presets,
            const)
        self.k = k + 1
        return t, loose, held, dom

    def update(self, x: np.ndarray) -> FitResult:
        """Feed ``x`` of shape (n, C); fits of the windows ending at each new sample."""
        x = np.asarray(x, dtype=float).reshape(-1, self.C)
        n = len(x)
        N, R = self.N, self.R
        if n == 0:
            e = np.zeros((0, self.C, len(self.presets_hz)))
            return FitResult(e, np.zeros((0, self.C)), e.copy(), e.copy(), np.zeros(0, bool))
        if self._ref is None:
            self._ref = x[0].copy()
        xr = x - self._ref
        k0 = self.k
        if n == 1 and k0 % R != 0 and k0 >= N:
            return self._update_one(xr[0])
        self._ordered()
        ext = np.concatenate([self._raw, xr])  # absolute indices k0-N+1 .. k0+n-1
        W = np.empty((n, self.C, len(self._omega)), dtype=complex)
        shift = np.empty(n, dtype=np.intp)  # j - anchor of each window end
        Q_hist = self._Q
        seg = k0 // R
        while seg * R < k0 + n:
            a = seg * R
            j0, j1 = max(a, k0), min(a + R, k0 + n)
            i0 = a - N + 1 if a >= k0 else k0  # first index accumulated in this call
            v = ext[i0 - k0 + N - 1: j1 - k0 + N - 1]  # (len, C)
            vals = self._terms(v, i0 - a + N - 1, j1 - a + N - 1)
            if a >= k0:
                # new segment: Q(a-N) = 0, sums start at a-N+1 (exact restart)
                Q = np.concatenate([np.zeros((1,) + vals.shape[1:], complex),
                                    np.cumsum(vals, axis=0)])  # indices a-N .. j1-1
                base = a - N
            else:
                cont = np.cumsum(np.concatenate([Q_hist[-1:], vals]), axis=0)[1:]
                Q = np.concatenate([Q_hist, cont])  # indices k0-N .. j1-1
                base = k0 - N
            js = np.arange(j0, j1)
            rot = self._phase_conj[js - a]  # e^{-jω(j-N+1-a)}
            W[j0 - k0: j1 - k0] = rot[:, None, :] * (Q[js - base] - Q[js - N - base])
            shift[j0 - k0: j1 - k0] = js - a
            Q_hist = Q[-N:]
            seg += 1
        self._Q = Q_hist.copy()
        self._raw = ext[-(N - 1):].copy() if N > 1 else self._raw
        self.k = k0 + n
        return self._finish(W, shift, k0, n)

    def _solve_block(self, b: np.ndarray):
        """θ = G⁻¹ b and bᵀθ for a long block (eq. 6) in q² passes over (n, C, P)
        arrays: the one-shot broadcast of the short path builds a q²·n·C·P
        temporary whose memory traffic made a whole segment slower per sample than
        sample-by-sample. Same products, same summation order: the same bits."""
        theta = np.empty_like(b)
        for i in range(self._q):
            _sum_products(self._gi[i], b, out=theta[i])
        return theta, _sum_products(theta, b)

    def _finish(self, W: np.ndarray, shift, k0: int, n: int) -> FitResult:
        """SSEs from the sliding sums; ``shift`` = window end - segment anchor (an int
        for a single sample, else an array)."""
        N, P, q = self.N, len(self.presets_hz), self._q
        if n == 1:
            valid = np.array([k0 >= N - 1])
            off = float(np.ravel(shift)[0]) - (N - 1) / 2.0  # same IEEE op as the array path
        else:
            valid = np.arange(k0, k0 + n) >= N - 1
            off = (shift - (N - 1) / 2.0)[:, None]
        b = np.empty((q, n, self.C, P))  # D^T x per preset, eq. (6)
        b[0] = W[:, :, :P].real  # Σ x cos ωt_m (relative time)
        b[1] = W[:, :, :P].imag  # Σ x sin ωt_m
        s1 = W[:, :, self._col_dc].real  # Σ x, (n, C)
        b[2] = s1[:, :, None]
        s2 = W[:, :, self._col_sq].real  # Σ x²
        base = s2 - s1 * s1 / N
        if self.detrend:
            # Σ x (m - (N-1)/2) from Σ x (n - a), with m = n - (j - N + 1)
            st = W[:, :, self._col_tr].real - off * s1
            b[3] = st[:, :, None]
            base = base - st * st / self._tc2
        if n <= 8:
            # np.add.reduce = np.sum without its Python wrapper (per-sample cost)
            theta = np.add.reduce(self._gi * b[None], axis=1)  # θ = G^{-1} D^T x, eq. (6)
            explained = np.add.reduce(theta * b, axis=0)  # x^T D θ
        else:
            theta, explained = self._solve_block(b)
        sse = np.subtract(s2[:, :, None], explained)  # eq. (8) = x^T x - x^T D θ
        np.maximum(sse, 0.0, out=sse)
        np.maximum(base, 0.0, out=base)
        return FitResult(sse=sse, sse_base=base, A=theta[0], B=theta[1], valid=valid)


def _sum_products(coef, b, out=None) -> np.ndarray:
    """``Σ_j coef[j] * b[j]`` accumulated left to right, as ``np.add.reduce`` does
    over a short outer axis (bit-identical), without its (q, q, n, C, P) temporary."""
    acc = np.multiply(coef[0], b[0], out=out)
    term = np.empty_like(acc)
    for j in range(1, len(b)):
        acc += np.multiply(coef[j], b[j], out=term)
    return acc


def direct_sse(x: np.ndarray, fs: float, presets_hz: np.ndarray, window: int,
               detrend: bool = False) -> np.ndarray:
    """Reference: literal eqs. (1)-(8) for every full window of 1-D ``x`` (with a
    ``D t`` column when ``detrend``).

    Returns (n, P) with NaN where the window is not yet full. O(N P) per sample.
    """
    x = np.asarray(x, dtype=float)
    out = np.full((len(x), len(presets_hz)), np.nan)
    for j in range(window - 1, len(x)):
        t = np.arange(j - window + 1, j + 1) / fs  # eq. (1), absolute time
        xn = x[j - window + 1: j + 1]
        for i, f in enumerate(presets_hz):
            w = 2.0 * np.pi * f
            cols = [np.cos(w * t), np.sin(w * t), np.ones_like(t)] + ([t] if detrend else [])
            D = np.column_stack(cols)  # eq. (4)
            theta = np.linalg.lstsq(D, xn, rcond=None)[0]  # eq. (6)
            xhat = D @ theta  # eq. (7)
            out[j, i] = np.sum((xn - xhat) ** 2)  # eq. (8)
    return out
