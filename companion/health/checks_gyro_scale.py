"""Gyro scale against the AHRS rates: the slope of gyro − AHRS rate on the rate
(``gyro~ahrs_rate.scale``, issue 14)."""

from __future__ import annotations

import math

import numpy as np

from .checkbase import CheckStatus, CrossCheck, EpochInputs, VectorResidual
from .checks_inertial import GyroVsAhrsRate
from .models import AHRS_RATE
from .residuals import ResidualSpec
from .scale_moments import WindowMoments

_add_reduce = np.add.reduce


class GyroScaleVsAhrsRate(CrossCheck):
    """The gyro's scale against the AHRS rates from small rate excursions: per axis
    the slope of the residual r = ω_gyro − ω_AHRS on ω_AHRS over the last
    ``window_s`` (≥ ``min_samples`` samples), judged against its own standard error;
    a fourth component ``pqr`` pools the three axes' slopes (a common scale error).

    A scale error k gives r = (k − 1)·ω + b + n: the slope is k − 1, the intercept
    takes the bias b (a bias or drift does not move the slope). The mean-rate checks
    see (k − 1)·ω̄, which is ≈ 0 in level flight, so a scale fault that starts there
    was invisible until the next turn (issue 14: 14–18 s); turbulence moves the
    rates by 0.003–0.016 rad/s RMS in level flight (JSBSim, 4 s windows), enough for
    the slope: SE ≈ s_e / (√N · std ω) ≈ 0.0045 / (√40 · 0.015) ≈ 0.05 at 10 Hz
    against k − 1 = 0.5. Two effects would bias the slope in clean flight:

    * time misalignment: at a sharp roll-in one sample carries r ≈ τ·ω̇ together
      with a large ω and alone tilts the fit (slope 0.5 on a clean JSBSim roll-in).
      Each sample is weighted by 1 / (σ_0² + σ_skew²), σ_skew the fast check's
      allowance |Δω|/T · max(skew, T/2) (:class:`SkewSigma`), σ_0 = ``noise_floor``;
    * the AHRS rate noise σ_a enters r with −1 and biases the least-squares slope
      by −σ_a² / var(ω) (errors in the regressor). Where the (weighted) spread of ω
      is ≥ ``min_excitation`` · s_e the bias is ≤ 1/min_excitation² (0.11 for 3) and
      the least-squares slope is used. Below that (calm air: issue 14, a k = 1.5
      fault read 0.2–0.3 there and waited 10.2 s for a gust) the slope is the
      instrumental-variable estimate with z_i = ½(ω_{i−1} + ω_{i+1}), the mean of
      the neighbouring AHRS samples (:func:`_iv_slope_and_error`): their noise is
      independent of sample i's, the rate itself is correlated over many samples,
      and the symmetric pair cancels a lag term τ·ω̇ to first order. It needs
      neighbours within ``iv_max_interval_s`` (0.25 s: at 2.5 Hz the rate decorrelates
      between samples and the estimate was slower than none, measured) and a first-stage
      correlation ≥ ``iv_min_correlation``, otherwise the axis says nothing. Where
      the instrument can be formed, least squares is used only if the instrument is
      also strong: in a steady turn in calm air ω_AHRS varies by its own noise alone,
      r = n_g − n_a regressed on ω + n_a has slope −1 with a tiny residual spread, the
      excitation gate passes, and `main` failed the gyro at 12σ (120 s ``turns_calm``
      flight at 50 Hz, ``check_outputs_identical.py``; at 2.5 Hz too, so this check
      uses neighbours up to ``iv_gate_max_interval_s`` = 1 s apart).

    σ = max(SE, learned, floor), SE low-passed with the residual's own filter (the
    slope is: a window with few, noisy samples keeps its large SE as long as the
    filter remembers its slope)."""

    name, sources, unit = "gyro~ahrs_rate.scale", ("gyro", "ahrs"), "1"
    isolation_sources = ("gyro", AHRS_RATE)  # rates only (GyroVsAhrsRate)

    def __init__(self, fast: GyroVsAhrsRate, spec: ResidualSpec, window_s: float = 4.0,
                 min_samples: int = 12, max_span_s: float = 8.0, min_excitation: float = 3.0,
                 noise_floor: float = 0.005, iv_max_interval_s: float = 0.25,
                 iv_min_correlation: float = 0.7, iv_gate_max_interval_s: float = 1.0):
        super().__init__()
        self.fast = fast
        self.window_s, self.min_samples, self.max_span_s = window_s, min_samples, max_span_s
        self.min_excitation, self.noise_floor = min_excitation, noise_floor
        self.iv_max_interval_s, self.iv_min_correlation = iv_max_interval_s, iv_min_correlation
        self.iv_gate_max_interval_s = iv_gate_max_interval_s
        self.residual = VectorResidual(self.name, ("p", "q", "r", "pqr"), spec)
        self.errors = HeldLowPass(4, spec.filter_tau_s, spec.max_gap_s)
        #: the window's samples and the running sums of their fits (scale_moments.py)
        self.window = WindowMoments(iv_gate_max_interval_s, iv_max_interval_s)

    def evaluate(self, now: float, epoch: EpochInputs) -> CheckStatus:
        fast = self.fast
        if fast.last_time != now:
            return self.hold(now)
        win = self.window
        rows = win.rows
        if fast.last_residual is not None:
            floor2 = self.noise_floor ** 2
            win.append(now, fast.last_ahrs_rate, fast.last_residual,
                       [1.0 / (floor2 + s * s) for s in fast.last_skew])
        while rows and (now - rows[0][0] > self.max_span_s or
                        (len(rows) > self.min_samples and now - rows[0][0] > self.window_s)):
            win.popleft()
        slopes, errors = [None] * 4, [0.0] * 4
        if len(rows) >= self.min_samples and fast.last_residual is not None:
            # per axis: a rate the neighbours do not predict is AHRS noise: least
            # squares reads −1 there (a steady calm turn), so it needs the instrument too
            for i, fit in enumerate(win.fits(self.min_samples, self.min_excitation,
                                             self.iv_min_correlation)):
                if fit is not None:
                    slopes[i], errors[i] = fit
        slopes[3], errors[3] = _pooled(slopes[:3], errors[:3])
        st = self.residual.update(now, slopes, self.errors.update(now, slopes, errors),
                                  learn=epoch.suspicious.isdisjoint(self.sources))
        return self.verdict(now, st)


class HeldLowPass:
    """Per component, a first-order low-pass (time constant ``tau_s``) of the values
    given with a slope; a component without one keeps its value, and forgets it after
    ``max_gap_s`` (when the residual's own filter restarts)."""

    def __init__(self, n: int, tau_s: float, max_gap_s: float):
        self.tau_s, self.max_gap_s = tau_s, max_gap_s
        self.value: list = [None] * n
        self.time_s: list = [None] * n

    def update(self, t: float, present, raw) -> list:
        out = []
        for i, (p, v) in enumerate(zip(present, raw)):
            last, held = self.time_s[i], self.value[i]
            if p is not None:
                if held is None or last is None or not 0.0 <= t - last <= self.max_gap_s:
                    held = v
                else:
                    dt = min(t - last, 1.0)
                    held += dt / (self.tau_s + dt) * (v - held)
                self.value[i], self.time_s[i] = held, t
            elif last is not None and t - last > self.max_gap_s:
                self.value[i] = self.time_s[i] = held = None
            out.append(held if held is not None else 0.0)
        return out


def _slope_and_error(x: np.ndarray, y: np.ndarray, w: np.ndarray, min_excitation: float):
    """(slope, its standard error) of the weighted fit y = s·x + b, or None when x
    does not vary by ``min_excitation`` × the fit's residual spread (both weighted)."""
    n = x.size
    sw = float(_add_reduce(w))  # w.sum() without its Python wrapper
    dx = x - float(w @ x) / sw
    sxx = float(w @ (dx * dx))
    if sxx <= 0.0:
        return None
    dy = y - float(w @ y) / sw
    b = float(w @ (dx * dy)) / sxx
    e = dy - b * dx
    see = float(w @ (e * e)) / (n - 2)  # weighted residual variance (unit weight)
    # weighted spread of x vs of the residual: Σw·dx²/Σw ≥ k² · Σw·e²/Σw · n/(n − 2)
    if sxx < min_excitation ** 2 * see * n:
        return None
    return b, math.sqrt(see / sxx)


def _iv_slope_and_error(x: np.ndarray, z: np.ndarray, y: np.ndarray, w: np.ndarray,
                        min_correlation: float):
    """(slope, its standard error) of y = s·x + b with the instrument z (weighted):
    s = Σw·z̃·ỹ / Σw·z̃·x̃, var s = s_e²·Σw·z̃² / (Σw·z̃·x̃)² (s_e² the weighted residual
    variance, z̃ … deviations from the weighted means). An error in x that z does not
    share does not bias s, unlike least squares. None when the weighted correlation of
    z and x is below ``min_correlation`` (a weak instrument: s has heavy tails)."""
    n = x.size
    sw, dx, dz, szx, szz, sxx = _instrument_moments(x, z, w)
    if not _strong(szx, szz, sxx, min_correlation):
        return None
    dy = y - float(w @ y) / sw
    b = float(w @ (dz * dy)) / szx
    e = dy - b * dx
    see = float(w @ (e * e)) / (n - 2)
    return b, math.sqrt(see * szz) / szx


def _instrument(x: np.ndarray, r: np.ndarray, w: np.ndarray, use: np.ndarray,
                min_correlation: float):
    """:func:`_iv_slope_and_error` on the interior samples ``use`` of a window, the
    mean of each one's two neighbours as instrument."""
    return _iv_slope_and_error(x[1:-1][use], 0.5 * (x[:-2] + x[2:])[use], r[1:-1][use],
                               w[1:-1][use], min_correlation)


def _instrument_is_strong(x: np.ndarray, w: np.ndarray, use: np.ndarray,
                          min_correlation: float) -> bool:
    """Whether :func:`_instrument` would give a fit (its correlation test alone, with
    the same operations): where the instrument only vouches for least squares, its
    slope and error are not needed (issue 15)."""
    _, _, _, szx, szz, sxx = _instrument_moments(x[1:-1][use], 0.5 * (x[:-2] + x[2:])[use],
                                                 w[1:-1][use])
    return _strong(szx, szz, sxx, min_correlation)


def _instrument_moments(x: np.ndarray, z: np.ndarray, w: np.ndarray):
    """(Σw, x̃, z̃, Σw·z̃·x̃, Σw·z̃², Σw·x̃²): the weighted deviations from the means and
    the moments both the instrumental slope and its strength test read."""
    sw = float(_add_reduce(w))
    dx = x - float(w @ x) / sw
    dz = z - float(w @ z) / sw
    return sw, dx, dz, float(w @ (dz * dx)), float(w @ (dz * dz)), float(w @ (dx * dx))


def _strong(szx: float, szz: float, sxx: float, min_correlation: float) -> bool:
    """The instrument's weighted correlation with x is positive and ≥ ``min_correlation``."""
    return not (szx <= 0.0 or szx * szx < min_correlation ** 2 * szz * sxx)


def _pooled(slopes, errors):
    """Inverse-variance mean of the axes' slopes and its standard error (a scale error
    common to the three axes: range setting, temperature), or (None, 0) with fewer
    than two axes."""
    terms = [(s, 1.0 / (e * e)) for s, e in zip(slopes, errors) if s is not None and e > 0.0]
    if len(terms) < 2:
        return None, 0.0
    total = sum(wt for _, wt in terms)
    return sum(s * wt for s, wt in terms) / total, 1.0 / math.sqrt(total)
