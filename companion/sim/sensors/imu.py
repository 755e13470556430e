"""IMU model: specific force and angular rate in body FRD, with

* white noise (spectral density, seen through the driver low-pass),
* a turn-on bias plus bias instability (first-order Gauss-Markov),
* scale-factor error and axis misalignment (a non-orthogonal 3x3 matrix),
* engine/propeller vibration whose frequency follows RPM (shaft orders), attenuated by
  the low-pass at its frequency, and the low-frequency structural vibration during an
  RPM reduction (Alam, ch. 4: down to ~0.5 Hz), with small gyro g-sensitivity,
* scheduled gyro bias steps.

    measured = (I + S) M true + b0 + b_gm(t) + vibration + noise      (per instrument)
"""

from __future__ import annotations

import math
from typing import Dict, Sequence

import numpy as np

from ..scenario import Failure, ImuSection, VibrationSection
from .common import butterworth2_gain, filtered_white_noise, gauss_markov


def vibration_field(trace, vib: VibrationSection, lpf_hz: float,
                    rng: np.random.Generator) -> Dict[str, np.ndarray]:
    """Vibration acceleration at every integration step (before sampling).

    Each component's phase is integrated from its instantaneous frequency, so a
    frequency that follows RPM stays continuous. Returns ``accel`` (n, 3), the
    dominant applied frequency ``freq_hz`` and its sensed amplitude ``amp_m_s2``.
    """
    rpm = np.maximum(trace["rpm"], 0.0)
    dt = trace.dt
    n = rpm.size
    shaft_hz = rpm / 60.0
    scale = (rpm / vib.reference_rpm) ** vib.rpm_exponent
    accel = np.zeros((n, 3))
    freqs, amps = [], []
    amp_axes = np.array([vib.amp_x_m_s2, vib.amp_y_m_s2, vib.amp_z_m_s2]).T  # (orders, 3)
    for order, amp3 in zip(vib.orders, amp_axes):
        f = order * shaft_hz
        phase = 2 * math.pi * np.cumsum(f) * dt + rng.uniform(0, 2 * math.pi)
        gain = scale * butterworth2_gain(f, lpf_hz)
        s = np.sin(phase) * gain
        accel += s[:, None] * amp3[None, :]
        freqs.append(f)
        amps.append(gain * float(np.linalg.norm(amp3)))
    if vib.low_active_below_rpm > 0:
        f = np.interp(rpm, vib.low_rpm, vib.low_hz)
        # fades in over the last 100 rpm above the threshold, so it never switches on hard
        weight = np.clip((vib.low_active_below_rpm - rpm) / 100.0, 0.0, 1.0)
        phase = 2 * math.pi * np.cumsum(f) * dt + rng.uniform(0, 2 * math.pi)
        gain = weight * vib.low_amp_m_s2 * butterworth2_gain(f, lpf_hz)
        s = np.sin(phase) * gain
        accel += s[:, None] * np.array([0.5, 0.0, 1.0])[None, :]
        freqs.append(f)
        amps.append(gain * math.sqrt(1.25))
    if freqs:
        F, A = np.vstack(freqs), np.vstack(amps)
        k = np.argmax(A, axis=0)
        cols = np.arange(n)
        freq_hz, amp = F[k, cols], A[k, cols]
        freq_hz = np.where(amp > 0, freq_hz, 0.0)
    else:
        freq_hz, amp = np.zeros(n), np.zeros(n)
    return {"accel": accel, "freq_hz": freq_hz, "amp_m_s2": amp}


def vibration_levels(accel: np.ndarray, dt: float) -> np.ndarray:
    """ArduPilot-style vibration level per axis (what its VIBRATION message reports):
    the high-passed accel (minus a 5 Hz low-pass) squared, low-passed at 2 Hz, sqrt."""
    from scipy.signal import butter, lfilter

    fs = 1.0 / dt
    b, a = butter(1, 5.0 / (fs / 2.0))
    hp = accel - lfilter(b, a, accel, axis=0)
    b2, a2 = butter(1, 2.0 / (fs / 2.0))
    return np.sqrt(np.maximum(lfilter(b2, a2, hp ** 2, axis=0), 0.0))


def _error_matrix(rng: np.random.Generator, scale_sigma: float, misalign_deg: float) -> np.ndarray:
    mis = rng.normal(0.0, math.radians(misalign_deg), (3, 3))
    np.fill_diagonal(mis, 0.0)
    scale = np.diag(1.0 + rng.normal(0.0, scale_sigma, 3))
    return scale @ (np.eye(3) + mis)


def simulate_imu(trace, idx: np.ndarray, rate_hz: float, p: ImuSection, vibration: Dict,
                 rng: np.random.Generator, failures: Sequence[Failure] = (),
                 vib_gyro_sens: float = 0.0) -> Dict[str, np.ndarray]:
    """Sample one IMU instance at integration steps ``idx`` (rate ``rate_hz``)."""
    n = idx.size
    T = 1.0 / rate_hz
    f_true = np.column_stack([trace["fx"][idx], trace["fy"][idx], trace["fz"][idx]])
    w_true = np.column_stack([trace["p"][idx], trace["q"][idx], trace["r"][idx]])
    Ma = _error_matrix(rng, p.accel_scale_sigma, p.misalignment_sigma_deg)
    Mg = _error_matrix(rng, p.gyro_scale_sigma, p.misalignment_sigma_deg)
    ba0 = rng.normal(0.0, p.accel_bias_sigma, 3)
    bg0 = rng.normal(0.0, p.gyro_bias_sigma, 3)
    ba = gauss_markov(rng, n, T, p.accel_bias_instability, p.bias_correlation_s, 3)
    bg = gauss_markov(rng, n, T, p.gyro_bias_instability, p.bias_correlation_s, 3)
    na = filtered_white_noise(rng, n, rate_hz, p.accel_noise_density, p.accel_lpf_hz)
    ng = filtered_white_noise(rng, n, rate_hz, p.gyro_noise_density, p.gyro_lpf_hz)
    vib_a = vibration["accel"][idx]
    accel = f_true @ Ma.T + ba0 + ba + na + vib_a
    gyro = w_true @ Mg.T + bg0 + bg + ng + vib_gyro_sens * vib_a[:, [1, 0, 2]]
    t = trace["t"][idx]
    for f in failures:
        if f.kind == "gyro_bias_step":
            on = (t >= f.start_s) & (t < (f.start_s + f.duration_s if f.duration_s else np.inf))
            gyro[on] += np.asarray(f.vector, dtype=float)
    temp = p.temperature_c + 0.5 * np.sin(2 * math.pi * t / 600.0)
    return {"accel": accel, "gyro": gyro, "temperature_c": temp,
            "accel_bias": ba0 + ba, "gyro_bias": bg0 + bg}
