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
    """Per sample (rows), preset and channel: SSE, the fit, the total sum of squares
    about the mean, and whether the window was full."""

    sse: np.ndarray  # (n, P, C) SSE of every preset (eq. 8)
    sst: np.ndarray  # (n, C)
    A: np.ndarray  # (n, P, C) fitted cosine amplitude (relative time)
    B: np.ndarray  # (n, P, C) fitted sine amplitude; sqrt(A² + B²) is origin-free
    valid: np.ndarray  # (n,) bool: a full window was available


class SlidingSineFit:
    """Recursive least-squares sinusoid fits of C channels over an N-sample window."""

    def __init__(self, fs: float, presets_hz: np.ndarray, window: int, channels: int = 1,
                 restart: int = 0):
        self.fs = float(fs)
        self.presets_hz = np.asarray(presets_hz, dtype=float)
        self.N = int(window)
        self.C = int(channels)
        self.R = int(restart) if restart > 0 else 4 * self.N
        P = len(self.presets_hz)
        omega = 2.0 * np.pi * self.presets_hz / self.fs  # rad per sample
        # columns: presets, then ω = 0 (for Σx), then the energy column (Σx²)
        self._omega = np.concatenate([omega, [0.0, 0.0]])
        m = np.arange(-(self.N - 1), self.R)
        self._phase = np.exp(1j * np.outer(m, self._omega))  # (N-1+R, P+2)
        # G = D^T D with relative times (eq. 6), identical for every window
        t = np.arange(self.N)
        cos, sin = np.cos(np.outer(t, omega)), np.sin(np.outer(t, omega))
        G = np.empty((P, 3, 3))
        G[:, 0, 0] = (cos * cos).sum(0)
        G[:, 1, 1] = (sin * sin).sum(0)
        G[:, 2, 2] = self.N
        G[:, 0, 1] = G[:, 1, 0] = (cos * sin).sum(0)
        G[:, 0, 2] = G[:, 2, 0] = cos.sum(0)
        G[:, 1, 2] = G[:, 2, 1] = sin.sum(0)
        Gi = np.linalg.inv(G)
        self._g = [Gi[:, i, j][None, :, None] for i, j in
                   ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))]
        self.reset()

    def reset(self) -> None:
        self.k = 0  # samples since reset (absolute index of the next sample)
        self._ref = None  # per-channel offset, reduces cancellation in Σx²
        self._raw = np.zeros((self.N - 1, self.C))  # last N-1 offset samples
        self._Q = np.zeros((self.N, len(self._omega), self.C), dtype=complex)  # Q(k-N..k-1)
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

    def _update_one(self, xr: np.ndarray):
        """One sample inside a running segment: O(presets), same arithmetic as the
        block path (so the result is bit-identical)."""
        N, k = self.N, self.k
        a = (k // self.R) * self.R
        vals = xr[None, None, :] * self._col
        vals[:, -1, :] = xr * xr
        vals = vals * self._phase[k - a + N - 1][None, :, None]
        q_prev = self._Q[(self._qpos - 1) % N]
        q_new = q_prev[None] + vals[0][None]
        oldest = self._Q[self._qpos]
        W = np.conj(self._phase[k - a])[None, :, None] * (q_new - oldest[None])
        self._Q[self._qpos] = q_new[0]
        self._qpos = (self._qpos + 1) % N
        if N > 1:
            self._raw[self._rpos] = xr
            self._rpos = (self._rpos + 1) % (N - 1)
        self.k = k + 1
        return W

    def update(self, x: np.ndarray) -> FitResult:
        """Feed ``x`` of shape (n, C); fits of the windows ending at each new sample."""
        x = np.asarray(x, dtype=float).reshape(-1, self.C)
        n = len(x)
        N, R = self.N, self.R
        if n == 0:
            e = np.zeros((0, len(self.presets_hz), self.C))
            return FitResult(e, np.zeros((0, self.C)), e.copy(), e.copy(), np.zeros(0, bool))
        if self._ref is None:
            self._ref = x[0].copy()
        xr = x - self._ref
        k0 = self.k
        if n == 1 and k0 % R != 0 and k0 >= N:
            return self._finish(self._update_one(xr[0]), k0, 1)
        self._ordered()
        ext = np.concatenate([self._raw, xr])  # absolute indices k0-N+1 .. k0+n-1
        W = np.empty((n, len(self._omega), self.C), dtype=complex)
        Q_hist = self._Q
        seg = k0 // R
        while seg * R < k0 + n:
            a = seg * R
            j0, j1 = max(a, k0), min(a + R, k0 + n)
            i0 = a - N + 1 if a >= k0 else k0  # first index accumulated in this call
            v = ext[i0 - k0 + N - 1: j1 - k0 + N - 1]  # (len, C)
            vals = v[:, None, :] * np.ones((1, len(self._omega), 1))
            vals[:, -1, :] = v * v  # energy column
            vals = vals * self._phase[i0 - a + N - 1: j1 - a + N - 1, :, None]
            if a >= k0:
                # new segment: Q(a-N) = 0, sums start at a-N+1
                Q = np.concatenate([np.zeros((1,) + vals.shape[1:], complex),
                                    np.cumsum(vals, axis=0)])  # indices a-N .. j1-1
                base = a - N
            else:
                cont = np.cumsum(np.concatenate([Q_hist[-1:], vals]), axis=0)[1:]
                Q = np.concatenate([Q_hist, cont])  # indices k0-N .. j1-1
                base = k0 - N
            js = np.arange(j0, j1)
            rot = np.conj(self._phase[js - N + 1 - a + N - 1])  # e^{-jω(j-N+1-a)}
            W[j0 - k0: j1 - k0] = rot[:, :, None] * (Q[js - base] - Q[js - N - base])
            Q_hist = Q[-N:]
            seg += 1
        self._Q = Q_hist.copy()
        self._raw = ext[-(N - 1):].copy() if N > 1 else self._raw
        self.k = k0 + n
        return self._finish(W, k0, n)

    def _finish(self, W: np.ndarray, k0: int, n: int) -> FitResult:
        N, P = self.N, len(self.presets_hz)
        valid = np.arange(k0, k0 + n) >= N - 1
        c = W[:, :P, :].real.copy()  # Σ x cos ωt_m (relative time)
        s = W[:, :P, :].imag.copy()  # Σ x sin ωt_m
        s1 = W[:, P:P + 1, :].real.copy()  # Σ x
        s2 = W[:, P + 1, :].real  # Σ x²
        g00, g11, g22, g01, g02, g12 = self._g
        A = g00 * c + g01 * s + g02 * s1  # θ = G^{-1} b, eq. (6)
        B = g01 * c + g11 * s + g12 * s1
        C = g02 * c + g12 * s + g22 * s1
        explained = A * c + B * s + C * s1  # x^T D θ
        sse = np.maximum(s2[:, None, :] - explained, 0.0)  # eq. (8) = x^T x - x^T D θ
        sst = np.maximum(s2 - s1[:, 0, :] ** 2 / N, 0.0)
        return FitResult(sse=sse, sst=sst, A=A, B=B, valid=valid)


def direct_sse(x: np.ndarray, fs: float, presets_hz: np.ndarray, window: int) -> np.ndarray:
    """Reference: literal eqs. (1)-(8) for every full window of 1-D ``x``.

    Returns (n, P) with NaN where the window is not yet full. O(N P) per sample.
    """
    x = np.asarray(x, dtype=float)
    out = np.full((len(x), len(presets_hz)), np.nan)
    for j in range(window - 1, len(x)):
        t = np.arange(j - window + 1, j + 1) / fs  # eq. (1), absolute time
        xn = x[j - window + 1: j + 1]
        for i, f in enumerate(presets_hz):
            w = 2.0 * np.pi * f
            D = np.column_stack([np.cos(w * t), np.sin(w * t), np.ones_like(t)])  # eq. (4)
            theta = np.linalg.lstsq(D, xn, rcond=None)[0]  # eq. (6)
            xhat = D @ theta  # eq. (7)
            out[j, i] = np.sum((xn - xhat) ** 2)  # eq. (8)
    return out
