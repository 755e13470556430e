"""Synthetic flights with exactly known truth, for tests and benchmarks.

A flight is a list of :class:`Segment` (duration, turn rate, climb angle, ground
speed), blended smoothly into each other. The aircraft flies coordinated:
bank ``φ = atan(V·ψ̇/g)``, pitch ``θ = γ + α``, no sideslip, no wind. Body rates come
from the Euler-angle rates (inverse of eq. 16) and the specific force is
``f^b = C_n^b (a^n - g^n)``, both evaluated on the sample grid with second-order
differences, so the IMU is kinematically consistent with the truth. Sensor errors
(gyro/accel bias, white noise, engine vibration, GNSS noise, glitches and
outages) are added on top with a seeded generator. Pure: no files, no clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..core import Component, Core, EpochPolicy
from ..physics import G0
from ..samples import GpsSample, ImuSample
from .geodesy import LocalTangentPlane

DEG = math.pi / 180.0


@dataclass(frozen=True)
class Segment:
    """One leg of a synthetic EKF test flight: duration, turn rate, climb angle, speed."""

    duration_s: float
    turn_rate_deg_s: float = 0.0
    climb_deg: float = 0.0
    speed_m_s: float = 20.0


@dataclass(frozen=True)
class Vibration:
    """A sinusoidal vibration added to the accelerometer (m/s² amplitude per axis).

    ``freq_hz`` may change linearly to ``freq_end_hz`` over ``[start_s, end_s]``
    (an engine changing RPM)."""

    freq_hz: float
    amplitude_m_s2: Tuple[float, float, float] = (0.0, 0.0, 3.0)
    start_s: float = 0.0
    end_s: float = float("inf")
    freq_end_hz: Optional[float] = None


@dataclass(frozen=True)
class SensorErrors:
    """Biases and noise put on the synthetic IMU and GPS samples."""

    gyro_bias_rad_s: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    accel_bias_m_s2: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro_noise_rad_s: float = 0.002
    accel_noise_m_s2: float = 0.05
    gps_noise_m: float = 0.5
    gps_alt_noise_m: float = 1.0
    gps_vel_noise_m_s: float = 0.1
    vibration: Tuple[Vibration, ...] = ()


@dataclass
class SyntheticFlight:
    """A synthetic flight for the EKF tests: IMU and GPS samples with their exact truth."""

    imu: List[ImuSample]
    gps: List[GpsSample]
    truth: Dict[str, np.ndarray]
    origin: Tuple[float, float, float]
    samples: list = field(default_factory=list)  # imu + gps merged by time

    def truth_at(self, name: str, times: Sequence[float]) -> np.ndarray:
        t = self.truth["t"]
        values = self.truth[name]
        if name == "yaw":
            return np.mod(np.interp(times, t, np.unwrap(values)), 2 * math.pi)
        return np.interp(times, t, values)


def _blend(segments: Sequence[Segment], t: np.ndarray, ramp_s: float):
    """Per-sample turn rate, climb angle and speed, cosine-blended at boundaries."""
    starts = np.cumsum([0.0] + [s.duration_s for s in segments[:-1]])
    out = []
    for attr in ("turn_rate_deg_s", "climb_deg", "speed_m_s"):
        vals = np.array([getattr(s, attr) for s in segments], dtype=float)
        y = np.full_like(t, vals[0])
        for k in range(1, len(segments)):
            x = np.clip((t - starts[k] + 0.5 * ramp_s) / ramp_s, 0.0, 1.0)
            w = 0.5 - 0.5 * np.cos(math.pi * x)
            y = y + (vals[k] - vals[k - 1]) * w
        out.append(y)
    return out


def simulate_flight(segments: Sequence[Segment], imu_rate_hz: float = 100.0,
                    gps_rate_hz: float = 5.0, errors: SensorErrors = SensorErrors(),
                    seed: int = 0, alpha_deg: float = 3.0, initial_yaw_deg: float = 30.0,
                    gps_outages: Sequence[Tuple[float, float]] = (),
                    gps_glitches: Sequence[Tuple[float, Tuple[float, float, float]]] = (),
                    origin: Tuple[float, float, float] = (40.0 * DEG, -80.0 * DEG, 300.0),
                    ramp_s: float = 3.0) -> SyntheticFlight:
    """Simulate IMU and GNSS samples along ``segments`` (see module doc).

    ``gps_outages``: (start, end) windows without fixes. ``gps_glitches``: (time,
    NED offset) – the fix nearest that time is displaced by the offset."""
    rng = np.random.default_rng(seed)
    duration = float(sum(s.duration_s for s in segments))
    dt = 1.0 / imu_rate_hz
    t = np.arange(0.0, duration, dt)
    n = t.size
    psi_dot_deg, gamma_deg, speed = _blend(segments, t, ramp_s)
    psi_dot = psi_dot_deg * DEG
    gamma = gamma_deg * DEG
    yaw = initial_yaw_deg * DEG + np.concatenate([[0.0], np.cumsum(0.5 * (psi_dot[1:] + psi_dot[:-1]) * dt)])
    airborne = speed > 1.0
    roll = np.arctan(speed * psi_dot / G0)
    pitch = gamma + np.where(airborne, alpha_deg * DEG, 0.0)
    roll_dot = np.gradient(roll, dt)
    pitch_dot = np.gradient(pitch, dt)
    sr, cr = np.sin(roll), np.cos(roll)
    sp, cp = np.sin(pitch), np.cos(pitch)
    sy, cy = np.sin(yaw), np.cos(yaw)
    # body rates from Euler rates (inverse of eq. 16)
    p = roll_dot - psi_dot * sp
    q = pitch_dot * cr + psi_dot * sr * cp
    r = -pitch_dot * sr + psi_dot * cr * cp
    vel = np.stack([speed * np.cos(gamma) * cy, speed * np.cos(gamma) * sy, -speed * np.sin(gamma)], axis=1)
    acc = np.gradient(vel, dt, axis=0)
    pos = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (vel[1:] + vel[:-1]) * dt, axis=0)])
    # C_b^n rows (eq. 14); f^b = C_n^b (a^n - g^n)
    c = np.empty((n, 3, 3))
    c[:, 0, 0] = cp * cy
    c[:, 0, 1] = -cr * sy + sr * sp * cy
    c[:, 0, 2] = sr * sy + cr * sp * cy
    c[:, 1, 0] = cp * sy
    c[:, 1, 1] = cr * cy + sr * sp * sy
    c[:, 1, 2] = -sr * cy + cr * sp * sy
    c[:, 2, 0] = -sp
    c[:, 2, 1] = sr * cp
    c[:, 2, 2] = cr * cp
    a_minus_g = acc - np.array([0.0, 0.0, G0])
    f_body = np.einsum("nji,nj->ni", c, a_minus_g)
    gyro_true = np.stack([p, q, r], axis=1)

    gyro = gyro_true + np.asarray(errors.gyro_bias_rad_s) + rng.normal(0.0, errors.gyro_noise_rad_s, (n, 3))
    accel = f_body + np.asarray(errors.accel_bias_m_s2) + rng.normal(0.0, errors.accel_noise_m_s2, (n, 3))
    for vib in errors.vibration:
        active = (t >= vib.start_s) & (t <= vib.end_s)
        f_end = vib.freq_hz if vib.freq_end_hz is None else vib.freq_end_hz
        span = max(min(vib.end_s, duration) - vib.start_s, 1e-9)
        tt = np.clip(t - vib.start_s, 0.0, span)
        phase = 2 * math.pi * (vib.freq_hz * tt + 0.5 * (f_end - vib.freq_hz) / span * tt * tt)
        for axis in range(3):
            accel[:, axis] += np.where(active, vib.amplitude_m_s2[axis] * np.sin(phase + axis), 0.0)

    imu = [ImuSample(float(t[i]), float(t[i]), tuple(accel[i].tolist()), tuple(gyro[i].tolist()),
                     0, "SYNTH") for i in range(n)]

    ltp = LocalTangentPlane(*origin)
    gps: List[GpsSample] = []
    step = max(int(round(imu_rate_hz / gps_rate_hz)), 1)
    glitch_idx = {int(round(gt / dt / step)) * step: off for gt, off in gps_glitches}
    for i in range(0, n, step):
        ti = float(t[i])
        if any(a <= ti < b for a, b in gps_outages):
            continue
        noise = rng.normal(0.0, 1.0, 3) * [errors.gps_noise_m, errors.gps_noise_m, errors.gps_alt_noise_m]
        ned = pos[i] + noise + np.asarray(glitch_idx.get(i, (0.0, 0.0, 0.0)))
        lat, lon, alt = ltp.to_geodetic(*ned)
        v = vel[i] + rng.normal(0.0, errors.gps_vel_noise_m_s, 3)
        gs = float(math.hypot(v[0], v[1]))
        gps.append(GpsSample(ti, ti, 3, lat, lon, alt, tuple(v.tolist()), gs,
                             math.atan2(v[1], v[0]) % (2 * math.pi),
                             errors.gps_noise_m, errors.gps_alt_noise_m, errors.gps_vel_noise_m_s,
                             12, 0, "SYNTH"))
    truth = {"t": t, "roll": roll, "pitch": pitch, "yaw": np.mod(yaw, 2 * math.pi),
             "pos_n": pos[:, 0], "pos_e": pos[:, 1], "pos_d": pos[:, 2],
             "vel_n": vel[:, 0], "vel_e": vel[:, 1], "vel_d": vel[:, 2],
             "gyro_true": gyro_true, "f_body": f_body}
    samples = sorted(imu + gps, key=lambda s: (s.time_s, 0 if isinstance(s, GpsSample) else 1))
    return SyntheticFlight(imu, gps, truth, origin, samples)


@dataclass
class RunResult:
    """Estimates recorded at every primary-IMU sample of a run."""

    t: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    yaw: np.ndarray  # NaN until the heading is initialised
    aiding: np.ndarray
    bias: np.ndarray  # (n, 3)
    pos: np.ndarray  # (n, 3) NaN until the position EKF starts
    vel: np.ndarray  # (n, 3) NED
    component: object = None


class _PrefilterStandIn(Component):
    """Leaves ``filtered(sample)`` in the cache for every IMU sample, as the pre-filter does."""

    name = "prefilter_stand_in"

    def __init__(self, filtered):
        self._filtered = filtered

    def observe(self, sample, cache) -> None:
        if isinstance(sample, ImuSample):
            cache.filtered_imu = self._filtered(sample)


def run_component(samples, component=None, config=None, filtered=None) -> RunResult:
    """Drive an :class:`~companion.ekf.component.EkfComponent` through a
    :class:`~companion.core.Core` of its own over ``samples`` and record its state
    after every IMU sample. ``filtered(sample) -> FilteredImu | None`` plays the
    pre-filter (a component ahead of the EKF). A component error, which the core
    counts and survives, is raised here at the end: a test must not pass over it."""
    from .component import EkfComponent
    from .config import EkfConfig

    comp = component or EkfComponent(config or EkfConfig())
    components = [comp] if filtered is None else [_PrefilterStandIn(filtered), comp]
    core = Core(components, EpochPolicy())
    rows = []
    nan3 = (math.nan, math.nan, math.nan)
    for s in samples:
        core.push(s)
        if isinstance(s, ImuSample):
            att = comp.attitude
            a = att.attitude()
            if a is None:
                rows.append((s.time_s, math.nan, math.nan, math.nan, 0.0) + nan3 + nan3 + nan3)
                continue
            yaw = a[2] if att.ekf.heading_initialized else math.nan
            pos = comp.position
            p = pos.position if pos.initialized else nan3
            v = pos.velocity_ned() if pos.initialized else nan3
            rows.append((s.time_s, a[0], a[1], yaw, 1.0 if att.accel_aiding else 0.0)
                        + att.bias + p + v)
    if core.errors:
        raise RuntimeError(f"component errors during the run: {core.errors}")
    arr = np.array(rows, dtype=float).reshape(-1, 14)
    return RunResult(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], arr[:, 4], arr[:, 5:8],
                     arr[:, 8:11], arr[:, 11:14], comp)


def angle_error(estimate: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Wrapped difference in (-π, π]."""
    return (estimate - truth + math.pi) % (2 * math.pi) - math.pi


def rms(values: np.ndarray) -> float:
    values = values[np.isfinite(values)]
    return float(np.sqrt(np.mean(values ** 2))) if values.size else math.nan
