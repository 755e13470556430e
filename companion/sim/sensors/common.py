"""Shared building blocks: rotations, Gauss-Markov processes, first-order lags."""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter
from scipy.spatial.transform import Rotation


def nav_to_body(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> Rotation:
    """Rotation taking NED vectors into body FRD (3-2-1 Euler yaw, pitch, roll)."""
    return Rotation.from_euler("ZYX", np.column_stack([yaw, pitch, roll])).inv()


def gauss_markov(rng: np.random.Generator, n: int, dt: float, sigma, tau_s: float,
                 dims: int = 1) -> np.ndarray:
    """First-order Gauss-Markov process, stationary std ``sigma``, correlation ``tau_s``.

    x[k] = a x[k-1] + sqrt(1 - a^2) sigma w[k], a = exp(-dt / tau); x[0] ~ N(0, sigma^2).
    """
    sigma = np.broadcast_to(np.asarray(sigma, dtype=float), (dims,))
    a = math.exp(-dt / max(tau_s, 1e-9))
    w = rng.standard_normal((n, dims))
    x0 = rng.standard_normal(dims)
    out = np.empty((n, dims))
    for j in range(dims):
        zi = np.array([a * x0[j]])
        out[:, j] = lfilter([math.sqrt(1 - a * a)], [1.0, -a], w[:, j], zi=zi)[0]
    return out * sigma


def first_order_lag(x: np.ndarray, dt: float, tau_s: float) -> np.ndarray:
    """y' = (x - y) / tau, discretised exactly for piecewise-constant input, y[0] = x[0]."""
    if tau_s <= 0:
        return np.asarray(x, dtype=float).copy()
    a = math.exp(-dt / tau_s)
    x = np.asarray(x, dtype=float)
    y, _ = lfilter([1 - a], [1.0, -a], x, zi=np.array([a * x[0]]))
    return y


def butterworth2_gain(f_hz: np.ndarray, fc_hz: float) -> np.ndarray:
    """|H(f)| of a 2nd-order Butterworth low-pass with cut-off ``fc_hz``."""
    return 1.0 / np.sqrt(1.0 + (np.asarray(f_hz) / fc_hz) ** 4)


def filtered_white_noise(rng: np.random.Generator, n: int, rate_hz: float, density: float,
                         lpf_hz: float, dims: int = 3) -> np.ndarray:
    """Sensor white noise of spectral density ``density`` (unit/sqrt(Hz)) seen through
    a 2nd-order low-pass at ``lpf_hz`` and sampled at ``rate_hz``.

    Below Nyquist the filter is applied in discrete time (samples are correlated);
    above it each sample is independent with std density * sqrt(ENBW), where the
    equivalent noise bandwidth of a 2nd-order Butterworth is pi/(2 sqrt 2) fc ~ 1.11 fc.
    """
    from scipy.signal import butter

    if lpf_hz < 0.45 * rate_hz:
        w = rng.standard_normal((n, dims)) * density * math.sqrt(rate_hz / 2.0)
        b, a = butter(2, lpf_hz / (rate_hz / 2.0))
        return lfilter(b, a, w, axis=0)
    return rng.standard_normal((n, dims)) * density * math.sqrt(1.11 * lpf_hz)
