"""Compiled per-sample kernels of the live pre-filter path (issue 15).

On a live link the pre-filter gets one IMU sample at a time. Its work per sample is
small — the FIR banks (C·L·K products) and one recursive sinusoid-fit step (C·P
presets, eqs. 2-8) — but through numpy it is ~100 calls on 3-element arrays, whose
overhead was ~190 µs a sample (4 % of a core at 200 Hz on its own). Each sample
depends on the state the previous one left (ring buffers, running sums), so numpy
cannot take a batch of them without waiting for the batch (the block path, with its
latency). These loops are the same arithmetic, compiled with numba (no fastmath, so
no reassociation and no FMA contraction: the sine fit is the numpy path's IEEE
operations in its order; the FIR sums over the taps in order, where BLAS may not, so
it agrees to rounding, as the block path does).

numba is imported on first use only (replay and the block path never need it), and
compiles with ``cache=True``: the first start on a machine compiles (about a second
or two), every later one loads the machine code from the cache (``NUMBA_CACHE_DIR``;
the service points it at its cache directory, :mod:`companion.service.design_store`).
"""

from __future__ import annotations

import numba as nb
import numpy as np

_jit = nb.njit(cache=True, nogil=True, fastmath=False)


@_jit
def fir_step(hist, pos, x, taps_rev, y):
    """Push ``x`` (C,) into the doubled ring ``hist`` (2L, C) at ``pos`` and write every
    bank's output ``y`` (C, K) = window (C, L) @ ``taps_rev`` (L, K). Returns the new
    ring position (what ``AdaptivePrefilter._fir`` does for one sample)."""
    L = taps_rev.shape[0]
    C = x.shape[0]
    for c in range(C):
        hist[pos, c] = x[c]
        hist[pos + L, c] = x[c]
    pos = (pos + 1) % L
    K = taps_rev.shape[1]
    for c in range(C):
        # banks innermost: independent sums (vectorised), each still in tap order
        for k in range(K):
            y[c, k] = 0.0
        for m in range(L):
            h = hist[pos + m, c]
            for k in range(K):
                y[c, k] += h * taps_rev[m, k]
    return pos


@_jit
def sine_fit_step(xr, k, R, N, Q, qpos, raw, rpos, mult, phase_conj, gi, col_dc, col_sq,
                  col_tr, detrend, tc2, floor2, valid, dof, f_enter, f_hold, bank_of_preset,
                  presets, const):
    """One sample of ``SlidingSineFit._update_one`` + ``_finish`` (n = 1) +
    ``AdaptivePrefilter._targets1``: updates the running sums ``Q`` (N, C, P+3) and the
    raw ring, then decides the wanted bank. Returns (qpos, rpos, target, loose, held,
    dominant_hz). ``gi`` is G⁻¹ as (q, q, C, P) (eq. 6)."""
    C = xr.shape[0]
    M = Q.shape[2]
    q = gi.shape[0]
    P = gi.shape[3]
    a = (k // R) * R
    r = k - a + N - 1
    s = k - a
    prev = (qpos - 1) % N
    W = np.empty(M, dtype=np.complex128)
    b = np.empty(4)
    th = np.empty(4)
    off = float(s) - (N - 1) / 2.0
    t = const
    loose = const
    dom_enter = np.inf
    dom_hold = np.inf
    held = False
    for c in range(C):
        x = xr[c]
        for j in range(M):
            m = mult[r, j]
            if j == col_sq:
                term = complex(x * x, 0.0)
            else:  # numpy's float * complex: x cast to x + 0j, then the complex product
                term = complex(x * m.real - 0.0 * m.imag, x * m.imag + 0.0 * m.real)
            q_new = Q[prev, c, j] + term
            W[j] = phase_conj[s, j] * (q_new - Q[qpos, c, j])
            Q[qpos, c, j] = q_new
        if N > 1:
            raw[rpos, c] = x
        s1 = W[col_dc].real
        s2 = W[col_sq].real
        base = s2 - s1 * s1 / N
        st = 0.0
        if detrend:
            st = W[col_tr].real - off * s1
            base = base - st * st / tc2
        if base < 0.0:
            base = 0.0
        # eq. (8): the lowest SSE preset, with its fitted amplitudes
        best = -1
        smin = 0.0
        a_best = 0.0
        b_best = 0.0
        for p in range(P):
            b[0] = W[p].real
            b[1] = W[p].imag
            b[2] = s1
            b[3] = st
            explained = 0.0
            for i in range(q):
                acc = gi[i, 0, c, p] * b[0]
                for jj in range(1, q):
                    acc = acc + gi[i, jj, c, p] * b[jj]
                th[i] = acc
                explained = th[i] * b[i] if i == 0 else explained + th[i] * b[i]
            sse = s2 - explained
            if sse < 0.0:
                sse = 0.0
            if best < 0 or sse < smin:
                best, smin, a_best, b_best = p, sse, th[0], th[1]
        ex = base - smin
        if not (valid and ex > 0.0 and a_best * a_best + b_best * b_best >= floor2[c]):
            continue
        lhs = ex * dof
        if lhs > f_enter * smin:
            t = min(t, bank_of_preset[best])
            dom_enter = min(dom_enter, presets[best])
        if lhs > f_hold * smin:
            held = True
            loose = min(loose, bank_of_preset[best])
            dom_hold = min(dom_hold, presets[best])
    qpos = (qpos + 1) % N
    if N > 1:
        rpos = (rpos + 1) % (N - 1)
    if dom_enter < np.inf:
        dom = dom_enter
    elif held:
        dom = dom_hold
    else:
        dom = np.nan
    return qpos, rpos, t, loose, held, dom


def warm_up() -> None:
    """Compile (first start) or load from the cache (every later one) both kernels
    for the argument types the pre-filter passes, on tiny arrays: the service calls
    this from a thread at start, so that the first filtered IMU sample does not wait
    for it (loading takes ~0.5 s, compiling ~2-4 s here)."""
    C, L, K, N, M, q, P = 3, 2, 2, 2, 5, 4, 2
    fir_step(np.zeros((2 * L, C)), 0, np.zeros(C), np.zeros((L, K)), np.zeros((C, K)))
    sine_fit_step(np.zeros(C), N, 4 * N, N, np.zeros((N, C, M), dtype=np.complex128), 0,
                  np.zeros((N - 1, C)), 0, np.zeros((5 * N, M), dtype=np.complex128),
                  np.zeros((5 * N, M), dtype=np.complex128), np.zeros((q, q, C, P)), P, P + 1,
                  P + 2, True, 1.0, np.zeros(C), True, 1.0, 1.0, 1.0, np.zeros(P, dtype=np.int64),
                  np.zeros(P), 0)
