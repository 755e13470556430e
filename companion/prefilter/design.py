"""Design of the bank of multistage low-pass filters (thesis ch. 4 §2.3, Tables 1-2).

Each bank is the cascade of

1. a Kaiser-windowed low-pass FIR (``scipy.signal.firwin``; eq. 9 is the Kaiser
   window), odd length, symmetric, and
2. a sym4 wavelet low-pass stage at decomposition level ``L`` (à trous: the sym4
   scaling filter ``dec_lo`` from PyWavelets, upsampled by 2 per level and convolved,
   §2.3).

Why the wavelet stage is "analysis + synthesis": sym4 is only *least asymmetric*, so
``dec_lo`` alone has a non-constant group delay. The approximation a wavelet
decomposition *reconstructs* at level L is the analysis filter followed by the
synthesis filter (``rec_lo`` = ``dec_lo`` reversed), i.e. the autocorrelation
``h_L * h_L[::-1]``. That product is exactly symmetric, so every bank is exactly
linear-phase and its group delay ``(len - 1) / 2`` samples is known exactly — which
is what the delayed fusion of thesis ch. 8 §8.3 relies on. ``L = 0`` means no
wavelet stage.

The bank is *designed from the sample rate*, not copied from Table 1: for each
required stop edge ``s`` (>= ``stop_db`` attenuation from ``s`` up to Nyquist) and
passband (within ±``pass_ripple_db`` up to ``p``) the design searches Kaiser length,
β, cut-off and wavelet level for the **shortest group delay** that meets both, and
among equal delays the widest -3 dB bandwidth. The mapping "dominant frequency ->
bank" (the paper's rule: the widest bandwidth that still attenuates the dominant
frequency by >= 15 dB) is then a monotone lookup on the stop edges.
"""

from __future__ import annotations

import hashlib
import math
import pickle
from dataclasses import dataclass
from functools import lru_cache
from typing import Tuple

import numpy as np
import pywt

_SYM4 = np.asarray(pywt.Wavelet("sym4").dec_lo, dtype=float)
_SYM4 = _SYM4 / _SYM4.sum()  # unit DC gain (PyWavelets normalises to sqrt(2))
_BETAS = (0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0)


def wavelet_lowpass(level: int) -> np.ndarray:
    """Symmetric sym4 approximation filter at ``level`` (analysis ∘ synthesis, à trous).

    ``h_L = h * up2(h) * up4(h) * ...`` (level-L scaling filter, §2.3), then
    ``h_L * h_L[::-1]``. Unit DC gain, length ``14 (2^L - 1) + 1``.
    """
    if level <= 0:
        return np.ones(1)
    h = _SYM4
    taps = h.copy()
    for j in range(1, level):
        up = np.zeros((len(h) - 1) * 2 ** j + 1)
        up[:: 2 ** j] = h
        taps = np.convolve(taps, up)
    return np.convolve(taps, taps[::-1])


def _amplitude(taps: np.ndarray, freqs_hz: np.ndarray, fs: float) -> np.ndarray:
    """Real (zero-phase) amplitude of a symmetric odd-length FIR at ``freqs_hz``."""
    taps = np.atleast_2d(taps)
    n = taps.shape[-1]
    c = (n - 1) // 2
    if n % 2 == 1 and n > 1:  # fold the symmetric halves: half the work
        m = np.arange(1, c + 1)
        folded = 2.0 * taps[:, c + 1:]
        return taps[:, c:c + 1] + folded @ np.cos(2.0 * np.pi * np.outer(m, freqs_hz) / fs)
    m = np.arange(n) - (n - 1) / 2.0
    return taps @ np.cos(2.0 * np.pi * np.outer(m, freqs_hz) / fs)


@dataclass(frozen=True)
class BankFilter:
    """One filter of the bank: the cascade's taps and what they guarantee."""

    taps: np.ndarray  # combined symmetric FIR (Kaiser * wavelet), unit DC gain
    kaiser_taps: int  # M + 1 of the Kaiser stage
    kaiser_beta: float
    kaiser_cutoff_hz: float
    wavelet_level: int
    pass_hz: float  # within ± pass ripple up to here
    stop_hz: float  # attenuation >= stop_db from here up to Nyquist
    bandwidth_hz: float  # -3 dB frequency of the cascade (reported "bandwidth")
    delay_samples: float  # exact group delay, (len - 1) / 2

    def delay_s(self, fs: float) -> float:
        return self.delay_samples / fs

    def response_db(self, freqs_hz, fs: float) -> np.ndarray:
        amp = np.abs(_amplitude(self.taps, np.atleast_1d(np.asarray(freqs_hz, float)), fs))[0]
        return 20.0 * np.log10(np.maximum(amp, 1e-12))


def _grid(lo: float, hi: float, step: float) -> np.ndarray:
    if hi <= lo:
        return np.array([lo])
    return np.linspace(lo, hi, max(2, int(math.ceil((hi - lo) / step)) + 1))


def kaiser_lowpass_matrix(numtaps: int, betas, cutoffs_hz, fs: float) -> np.ndarray:
    """``signal.firwin(numtaps, fc, window=("kaiser", beta), fs=fs)`` for every
    (beta, fc) pair at once, shape (len(betas) * len(cutoffs), numtaps).

    Same formula as firwin (windowed sinc scaled to unit DC gain); a test checks
    it against firwin itself.
    """
    m = np.arange(numtaps) - (numtaps - 1) / 2.0
    win = _kaiser_windows(numtaps, tuple(betas))  # (B, n), eq. (9)
    sinc = np.sinc(2.0 * np.asarray(cutoffs_hz)[:, None] / fs * m[None, :])  # (C, n)
    taps = (win[:, None, :] * sinc[None, :, :]).reshape(-1, numtaps)
    return taps / taps.sum(axis=1, keepdims=True)


@lru_cache(maxsize=512)
def _kaiser_windows(numtaps: int, betas: Tuple[float, ...]) -> np.ndarray:
    """``np.kaiser(numtaps, b)`` for each ``b``, read-only: a bank's search asks for the
    same lengths again and again (50 Hz: 798 windows, 154 distinct; ``np.i0`` was half
    of the design's time, issue 15), and the same call gives the same bits."""
    win = np.array([np.kaiser(numtaps, b) for b in betas])
    win.flags.writeable = False
    return win


@dataclass(frozen=True)
class FilterSpec:
    """What one bank must meet (all in Hz / dB)."""

    pass_hz: float
    stop_hz: float
    stop_db: float = 15.0
    pass_ripple_db: float = 1.0
    #: optional deeper attenuation far from the edge (noise smoothing, the paper's
    #: reason for the wavelet stage): >= deep_db for f >= deep_factor * stop_hz
    deep_db: float = 0.0
    deep_factor: float = 2.0


def _check(taps_rows: np.ndarray, spec: FilterSpec, fs: float, step_hz: float):
    """Boolean mask of rows of symmetric taps meeting ``spec`` on a grid."""
    nyq = fs / 2.0
    f_pass = _grid(0.0, spec.pass_hz, spec.pass_hz / 16.0)
    f_stop = _grid(spec.stop_hz, nyq, step_hz)
    amp_p = _amplitude(taps_rows, f_pass, fs)
    lo, hi = 10.0 ** (-spec.pass_ripple_db / 20.0), 10.0 ** (spec.pass_ripple_db / 20.0)
    ok = np.all((amp_p >= lo) & (amp_p <= hi), axis=1)
    rows = np.flatnonzero(ok)
    if len(f_stop) > 8 * _COARSE and len(rows) > 1:
        # most candidates fail the stop band at some frequency: every _COARSE-th grid
        # point rejects them first, and only the rest take the whole grid (the long
        # stop-band grid was most of a 200 Hz design's time, issue 15)
        # (with a 1e-9 margin: a subset's product may round its last bit otherwise than
        # the whole grid's, and the coarse pass must never reject what the full one keeps)
        rows = rows[_stop_ok(taps_rows[rows], spec, f_stop[::_COARSE], fs, margin=1e-9)]
    ok[:] = False
    if len(rows):
        ok[rows] = _stop_ok(taps_rows[rows], spec, f_stop, fs)
    return ok


#: the stop band is first checked at every _COARSE-th point of its grid
_COARSE = 8


def _stop_ok(taps_rows: np.ndarray, spec: FilterSpec, f_stop: np.ndarray, fs: float,
             margin: float = 0.0):
    """Rows attenuating >= ``stop_db`` (and ``deep_db`` far out) at every ``f_stop``
    (amplitude limits widened by the relative ``margin``)."""
    amp_s = np.abs(_amplitude(taps_rows, f_stop, fs))
    ok = np.all(amp_s <= 10.0 ** (-spec.stop_db / 20.0) * (1.0 + margin), axis=1)
    if spec.deep_db > 0.0:
        deep = f_stop >= spec.deep_factor * spec.stop_hz
        if np.any(deep):
            ok &= np.all(amp_s[:, deep] <= 10.0 ** (-spec.deep_db / 20.0) * (1.0 + margin),
                         axis=1)
    return ok


def _bandwidth(taps: np.ndarray, fs: float) -> float:
    """-3 dB frequency: first frequency where the amplitude falls below 1/sqrt(2)."""
    # imported here: only a bank design needs scipy.signal (0.1 s of CPU per process,
    # spent for nothing by every replay of an IMU below min_rate_hz, issue 15)
    from scipy import signal

    f = np.linspace(0.0, fs / 2.0, 4097)
    w, h = signal.freqz(taps, worN=f, fs=fs)
    below = np.flatnonzero(np.abs(h) < 1.0 / math.sqrt(2.0))
    if not len(below):
        return fs / 2.0
    i = below[0]  # interpolate between the straddling grid points
    a0, a1 = abs(h[i - 1]), abs(h[i])
    return float(f[i - 1] + (a0 - 1.0 / math.sqrt(2.0)) / (a0 - a1) * (f[i] - f[i - 1]))


def _candidates(delay: int, spec: FilterSpec, fs: float, levels, margin_db: float):
    """Feasible (kaiser taps, beta, cutoff, level) designs with exactly ``delay``."""
    tight = FilterSpec(spec.pass_hz, spec.stop_hz, spec.stop_db + margin_db,
                       spec.pass_ripple_db, spec.deep_db + (margin_db if spec.deep_db else 0.0),
                       spec.deep_factor)
    step = fs / (8.0 * (2 * delay + 1))
    cutoffs = np.linspace(spec.pass_hz, spec.stop_hz, 19)
    found = []
    for level in levels:
        wave = wavelet_lowpass(level)
        kd = delay - (len(wave) - 1) // 2
        if kd < 0:
            continue
        numtaps = 2 * kd + 1
        if numtaps == 1:
            kt, params = np.ones((1, 1)), [(0.0, fs / 2.0)]
        else:
            kt = kaiser_lowpass_matrix(numtaps, _BETAS, cutoffs, fs)
            params = [(b, float(c)) for b in _BETAS for c in cutoffs]
        rows = np.array([np.convolve(k, wave) for k in kt])
        for i in np.flatnonzero(_check(rows, tight, fs, step)):
            found.append((rows[i], numtaps, params[i][0], params[i][1], level))
    return found


def design_filter(fs: float, spec: FilterSpec, *, levels=(0, 1, 2, 3), margin_db: float = 0.3,
                  max_delay_s: float = 2.0) -> BankFilter:
    """Shortest-delay Kaiser + sym4 cascade meeting ``spec``; widest -3 dB bandwidth
    among equal delays. Raises ``ValueError`` when none exists within ``max_delay_s``.
    """
    nyq = fs / 2.0
    if not 0.0 < spec.pass_hz < spec.stop_hz < nyq:
        raise ValueError(f"need 0 < pass {spec.pass_hz} < stop {spec.stop_hz} < Nyquist {nyq}")
    limit = max(2, int(max_delay_s * fs))
    memo = {}

    def candidates(delay):  # the searches below visit some delays twice (50 Hz: 80 → 55)
        if delay not in memo:
            memo[delay] = _candidates(delay, spec, fs, levels, margin_db)
        return memo[delay]

    lo, hi = 0, 4  # exponential then binary search; feasibility ~monotone in delay
    while not candidates(hi):
        lo = hi
        if hi >= limit:
            raise ValueError(f"no filter for {spec} within {max_delay_s} s at {fs} Hz")
        hi = min(2 * hi, limit)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if candidates(mid):
            hi = mid
        else:
            lo = mid
    # feasibility is only roughly monotone: also look a few delays below for holes
    f_bw = np.linspace(0.0, nyq, 1025)
    for delay in list(range(max(1, hi - 3), hi + 1)) + list(range(hi + 1, hi + 40)):
        found = candidates(delay)
        if not found:
            continue
        amp = np.abs(_amplitude(np.array([c[0] for c in found]), f_bw, fs))
        first_below = np.argmax(amp < 1.0 / math.sqrt(2.0), axis=1)
        for i in np.argsort(-first_below, kind="stable"):
            taps, numtaps, beta, cutoff, level = found[i]
            if _check(taps[None, :], spec, fs, fs / (32.0 * len(taps)))[0]:  # dense re-check
                return BankFilter(taps=taps, kaiser_taps=numtaps, kaiser_beta=beta,
                                  kaiser_cutoff_hz=cutoff, wavelet_level=level,
                                  pass_hz=spec.pass_hz, stop_hz=spec.stop_hz,
                                  bandwidth_hz=_bandwidth(taps, fs),
                                  delay_samples=(len(taps) - 1) / 2.0)
    raise ValueError(f"no verified filter for {spec} at {fs} Hz")  # pragma: no cover


@dataclass(frozen=True)
class BankConfig:
    """Sample-rate-independent description of the bank (Hz, dB)."""

    protect_hz: float = 0.2  # every bank passes up to here within ± pass_ripple_db
    stop_db: float = 15.0  # the paper's rule (Table 1): >= 15 dB at the dominant freq
    pass_ripple_db: float = 1.0
    narrowest_stop_hz: float = 1.25  # lowest stop edge (covers vibrations >= 1.5 Hz)
    bank_ratio: float = 1.2  # successive stop edges grow by at least this factor
    stop_grid_hz: float = 0.5  # stop edges sit on p_i - step/2 of the preset grid
    constant_pass_hz: float = 2.0  # constant (gyro) bank: flat up to here
    constant_stop_hz: float = 10.0  # ... and >= stop_db from here (thesis ch. 8: 10 Hz)
    min_wavelet_level: int = 0
    max_wavelet_level: int = 2


@dataclass(frozen=True)
class FilterBank:
    """The bank at one sample rate; index 0 is the narrowest, the last is the
    constant-bandwidth bank (gyros, and accelerometers without periodic vibration)."""

    sample_rate_hz: float
    filters: Tuple[BankFilter, ...]

    @property
    def constant_index(self) -> int:
        return len(self.filters) - 1

    @property
    def stop_edges_hz(self) -> np.ndarray:
        return np.array([f.stop_hz for f in self.filters])

    @property
    def delays_s(self) -> np.ndarray:
        return np.array([f.delay_samples for f in self.filters]) / self.sample_rate_hz

    @property
    def bandwidths_hz(self) -> np.ndarray:
        return np.array([f.bandwidth_hz for f in self.filters])

    def index_for(self, frequency_hz: float) -> int:
        """The paper's rule: the widest bank that still attenuates ``frequency_hz`` by
        >= stop_db, i.e. the last stop edge <= frequency; the narrowest bank when the
        frequency is below every stop edge (best effort: nothing meets 15 dB there
        without also cutting the protected band)."""
        k = int(np.searchsorted(self.stop_edges_hz, frequency_hz, side="right")) - 1
        return max(k, 0)

    def taps_matrix(self) -> np.ndarray:
        """(K, Lmax) taps, zero-padded at the end (padding changes nothing)."""
        n = max(len(f.taps) for f in self.filters)
        out = np.zeros((len(self.filters), n))
        for k, f in enumerate(self.filters):
            out[k, : len(f.taps)] = f.taps
        return out


def bank_stop_edges(fs: float, cfg: BankConfig) -> Tuple[np.ndarray, float, float]:
    """Adaptive stop edges (thinned preset-cell edges) and the constant bank's edges."""
    const_stop = min(cfg.constant_stop_hz, 0.4 * fs)
    const_pass = min(cfg.constant_pass_hz, const_stop / 3.0)
    grid = np.arange(cfg.stop_grid_hz / 2.0, const_stop, cfg.stop_grid_hz)
    edges = []
    for s in grid:
        if s + 1e-9 < cfg.narrowest_stop_hz or s >= const_stop - 1e-9:
            continue
        if not edges or s >= edges[-1] * cfg.bank_ratio - 1e-9:
            edges.append(float(s))
    return np.array(edges), const_pass, const_stop


#: optional persistent store for designed banks, provided by the edge (the live service
#: sets one so that a restart does not spend seconds re-designing; see
#: :func:`use_design_store`). The core itself never touches files.
_design_store = None


def use_design_store(store) -> None:
    """Keep designed banks in ``store`` (an object with ``get(key) -> bytes | None`` and
    ``put(key, bytes)``), or stop doing so with ``None``."""
    global _design_store
    _design_store = store
    design_bank.cache_clear()


@lru_cache(maxsize=32)
def design_bank(fs: float, cfg: BankConfig = BankConfig()) -> FilterBank:
    """Design the whole bank for sample rate ``fs`` (cached per (fs, cfg), in the
    process and, when the edge provides one, in a persistent design store)."""
    store = _design_store
    if store is None:
        return _design_bank(fs, cfg)
    key = hashlib.sha256(repr((DESIGN_VERSION, float(fs), cfg)).encode()).hexdigest()
    blob = store.get(key)
    if blob is not None:
        try:
            bank = pickle.loads(blob)
            if isinstance(bank, FilterBank) and bank.sample_rate_hz == float(fs):
                return bank
        except Exception:  # noqa: BLE001 - a damaged entry is simply designed again
            pass
    bank = _design_bank(fs, cfg)
    store.put(key, pickle.dumps(bank, protocol=pickle.HIGHEST_PROTOCOL))
    return bank


#: bump when the design procedure changes, so stored banks from older code are ignored
DESIGN_VERSION = 1


def _design_bank(fs: float, cfg: BankConfig) -> FilterBank:
    edges, const_pass, const_stop = bank_stop_edges(fs, cfg)
    levels = tuple(range(cfg.min_wavelet_level, cfg.max_wavelet_level + 1))
    filters = []
    for s in edges:
        if cfg.protect_hz >= s:
            continue
        filters.append(design_filter(fs, FilterSpec(cfg.protect_hz, float(s), cfg.stop_db,
                                                    cfg.pass_ripple_db), levels=levels))
    const = design_filter(fs, FilterSpec(max(const_pass, cfg.protect_hz), const_stop,
                                         cfg.stop_db, cfg.pass_ripple_db), levels=levels)
    # an adaptive bank at least as wide as the constant one would never be the better
    # choice (happens when 0.4 fs clips the constant stop edge onto the last one)
    filters = [f for f in filters if f.bandwidth_hz < const.bandwidth_hz]
    filters.append(const)
    return FilterBank(sample_rate_hz=float(fs), filters=tuple(filters))
