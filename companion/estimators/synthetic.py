"""Kinematic synthetic flights with exact truth, for estimator tests and benchmarks.

Not a flight simulator (that is :mod:`companion.sim`): a trajectory is built from
piecewise-constant TAS, turn rate and flight-path angle (smoothly blended), flown
*coordinated* (bank chosen so the specific force has no lateral component) in a
steady wind, with an angle of attack that follows the lift law
α = α0 + B·n/V² (n = load factor). Everything else — attitude, body rates, specific
force, magnetic field, GPS velocity, pressures — follows from kinematics, so the
estimators of Kosacki & Tomczyk can be checked against exact expectations. Optional white
noise and quantisation (GPS course in cdeg, …) make them earn their keep.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..physics import G0, RHO0
from ..samples import AirDataSample, AttitudeSample, GpsSample, ImuSample, MagSample

@dataclass(frozen=True)
class Segment:
    """One leg of a synthetic estimator test flight: duration, TAS, turn rate, flight-path angle."""

    duration_s: float
    tas_m_s: float = 25.0
    turn_rate_rad_s: float = 0.0  # of the air-velocity direction (≈ heading rate)
    gamma_rad: float = 0.0  # flight-path angle relative to the air


@dataclass
class Noise:
    """White noise put on the synthetic sensor samples (σ per sensor)."""

    accel_m_s2: float = 0.0
    gyro_rad_s: float = 0.0
    gps_vel_m_s: float = 0.0
    tas_m_s: float = 0.0
    baro_m: float = 0.0
    mag_gauss: float = 0.0
    quantise: bool = False


@dataclass
class SyntheticFlight:
    """A kinematic synthetic flight for the estimator tests: samples and their exact truth."""

    samples: List[object]
    truth: Dict[str, np.ndarray]

    def at(self, name: str, t) -> np.ndarray:
        """Truth ``name`` interpolated at times ``t`` (angles unwrapped first)."""
        y = self.truth[name]
        if name in ("yaw", "track"):
            return np.mod(np.interp(t, self.truth["t"], np.unwrap(y)), 2 * np.pi)
        return np.interp(t, self.truth["t"], y)


def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def _rot_y(a):
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def _rot_x(a):
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def kinematic_flight(segments: Sequence[Segment], imu_rate_hz: float = 50.0,
                     wind_ne: Tuple[float, float] = (0.0, 0.0), alpha0_rad: float = -0.02,
                     lift_b: float = 40.0, heading0_rad: float = 0.0, alt0_m: float = 300.0,
                     blend_s: float = 2.0, noise: Optional[Noise] = None, seed: int = 0,
                     gps_rate_hz: float = 5.0, air_rate_hz: float = 10.0,
                     mag_rate_hz: float = 10.0, ahrs_rate_hz: float = 2.5,
                     declination_rad: float = 0.15, t0_s: float = 10.0) -> SyntheticFlight:
    """Build a flight; ``lift_b`` is B in α = α0 + B·n/V² (rad·m²/s²)."""
    noise = noise or Noise()
    rng = np.random.default_rng(seed)
    dt = 1.0 / 200.0
    total = sum(s.duration_s for s in segments)
    t = np.arange(0.0, total, dt)
    bounds = np.cumsum([0.0] + [s.duration_s for s in segments])
    idx = np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, len(segments) - 1)

    def smooth(values):
        raw = np.array([values[i] for i in idx], dtype=float)
        n = max(int(blend_s / dt), 1)
        pad = np.concatenate([np.full(n, raw[0]), raw, np.full(n, raw[-1])])
        kernel = np.hanning(2 * n + 1)
        kernel /= kernel.sum()
        return np.convolve(pad, kernel, mode="same")[n:-n]

    v = smooth([s.tas_m_s for s in segments])
    chi_dot = smooth([s.turn_rate_rad_s for s in segments])
    gamma = smooth([s.gamma_rad for s in segments])
    chi = heading0_rad + np.concatenate([[0.0], np.cumsum(0.5 * (chi_dot[1:] + chi_dot[:-1]) * dt)])
    va = np.stack([v * np.cos(gamma) * np.cos(chi), v * np.cos(gamma) * np.sin(chi),
                   -v * np.sin(gamma)], -1)
    vg = va + np.array([wind_ne[0], wind_ne[1], 0.0])
    acc = np.gradient(vg, dt, axis=0)
    f_ned = acc - np.array([0.0, 0.0, G0])
    r_path = _rot_z(chi) @ _rot_y(gamma)
    f_path = np.einsum("nji,nj->ni", r_path, f_ned)
    mu = np.arctan2(f_path[:, 1], -f_path[:, 2])  # coordinated: no lateral force
    n_load = np.hypot(f_path[:, 1], f_path[:, 2]) / G0
    alpha = alpha0_rad + lift_b * n_load / (v * v)
    r_nb = r_path @ _rot_x(mu) @ _rot_y(alpha)
    roll = np.arctan2(r_nb[:, 2, 1], r_nb[:, 2, 2])
    pitch = -np.arcsin(np.clip(r_nb[:, 2, 0], -1, 1))
    yaw = np.mod(np.arctan2(r_nb[:, 1, 0], r_nb[:, 0, 0]), 2 * np.pi)
    omega_m = np.einsum("nji,njk->nik", r_nb[:-1], r_nb[1:])  # R_k^T R_k+1
    w = np.stack([omega_m[:, 2, 1] - omega_m[:, 1, 2], omega_m[:, 0, 2] - omega_m[:, 2, 0],
                  omega_m[:, 1, 0] - omega_m[:, 0, 1]], -1) / (2 * dt)
    w = np.vstack([w, w[-1:]])
    w = 0.5 * (w + np.vstack([w[:1], w[:-1]]))  # centre the forward difference
    f_body = np.einsum("nji,nj->ni", r_nb, f_ned)
    incl = math.radians(65.0)
    m_ned = 0.5 * np.array([math.cos(incl) * math.cos(declination_rad),
                            math.cos(incl) * math.sin(declination_rad), math.sin(incl)])
    m_body = np.einsum("nji,j->ni", r_nb, m_ned)
    alt = alt0_m + np.concatenate([[0.0], np.cumsum(-0.5 * (vg[1:, 2] + vg[:-1, 2]) * dt)])
    temp = 288.15 - 0.0065 * alt
    p_static = 101325.0 * (temp / 288.15) ** (1.0 / 0.190263)
    rho = p_static / (287.053 * temp)
    ias = v * np.sqrt(rho / RHO0)
    gs = np.hypot(vg[:, 0], vg[:, 1])
    track = np.mod(np.arctan2(vg[:, 1], vg[:, 0]), 2 * np.pi)

    samples: List[Tuple[float, int, object]] = []
    tt = t + t0_s

    def every(rate):
        step = max(int(round(1.0 / (rate * dt))), 1)
        return range(0, len(t), step)

    for i in every(imu_rate_hz):
        f = f_body[i] + rng.normal(0.0, noise.accel_m_s2, 3) if noise.accel_m_s2 else f_body[i]
        g = w[i] + rng.normal(0.0, noise.gyro_rad_s, 3) if noise.gyro_rad_s else w[i]
        samples.append((tt[i], 0, ImuSample(float(tt[i]), float(tt[i]), tuple(map(float, f)),
                                            tuple(map(float, g)), 0, "SIM_IMU")))
    for i in every(gps_rate_hz):
        vel = vg[i] + (rng.normal(0.0, noise.gps_vel_m_s, 3) if noise.gps_vel_m_s else 0.0)
        speed = float(math.hypot(vel[0], vel[1]))
        course = math.atan2(vel[1], vel[0]) % (2 * math.pi)
        if noise.quantise:
            speed = round(speed, 2)
            course = math.radians(round(math.degrees(course), 2)) % (2 * math.pi)
        samples.append((tt[i], 1, GpsSample(float(tt[i]), float(tt[i]), 3,
                                            vel_ned_m_s=tuple(map(float, vel)),
                                            ground_speed_m_s=speed, course_rad=course,
                                            source="SIM_GPS")))
    for i in every(air_rate_hz):
        tas = float(v[i] + (rng.normal(0.0, noise.tas_m_s) if noise.tas_m_s else 0.0))
        ps = float(p_static[i] + (rng.normal(0.0, noise.baro_m * 11.5) if noise.baro_m else 0.0))
        if noise.quantise:
            tas = round(tas, 1)
        samples.append((tt[i], 2, AirDataSample(float(tt[i]), float(tt[i]),
                                                ias_m_s=float(ias[i] * tas / v[i]), tas_m_s=tas,
                                                static_pressure_pa=ps,
                                                temperature_k=float(temp[i]), source="SIM_AIR")))
    for i in every(mag_rate_hz):
        m = m_body[i] + (rng.normal(0.0, noise.mag_gauss, 3) if noise.mag_gauss else 0.0)
        samples.append((tt[i], 3, MagSample(float(tt[i]), float(tt[i]), tuple(map(float, m)),
                                            0, "SIM_MAG")))
    for i in every(ahrs_rate_hz):
        samples.append((tt[i], 4, AttitudeSample(float(tt[i]), float(tt[i]), float(roll[i]),
                                                 float(pitch[i]), float(yaw[i]),
                                                 tuple(map(float, w[i])), "ATTITUDE")))
    samples.sort(key=lambda s: (s[0], s[1]))
    truth = {"t": tt, "roll": roll, "pitch": pitch, "yaw": yaw, "track": track, "gs": gs,
             "tas": v, "alpha": alpha, "gamma": gamma, "p": w[:, 0], "q": w[:, 1], "r": w[:, 2],
             "wind_n": np.full_like(t, wind_ne[0]), "wind_e": np.full_like(t, wind_ne[1])}
    return SyntheticFlight([s[2] for s in samples], truth)


def run_pipeline(samples, config=None, drop: Sequence[Tuple[str, float]] = (), core=None):
    """Push samples through a core; returns ``(core, snapshots)``.

    ``core``: the :class:`~companion.core.Core` to drive; by default one holding only
    the estimators frontend (isolated from the other components; for the whole chain
    pass ``companion.pipeline.build_core(config)``).
    ``drop``: (stream, start_time_s) pairs — samples of that kind ("ahrs", "gps",
    "airspeed", "mag", "imu") at or after the time are withheld, a simple loss.
    """
    from ..core import Core, EpochPolicy
    from .frontend import build_frontend

    kinds = {"ahrs": AttitudeSample, "gps": GpsSample, "airspeed": AirDataSample,
             "mag": MagSample, "imu": ImuSample}
    if core is None:
        core = Core([build_frontend(config)], EpochPolicy())
    out = []
    for s in samples:
        if any(isinstance(s, kinds[k]) and s.time_s >= t for k, t in drop):
            continue
        snap = core.push(s)
        if snap is not None:
            out.append(snap)
    return core, out


def circuit(turn_deg_s: float = 12.0, tas: float = 25.0) -> List[Segment]:
    """A traffic-pattern-like flight: legs, four 90° turns, a climb and a descent."""
    rate = math.radians(turn_deg_s)
    quarter = (math.pi / 2) / rate
    legs = [Segment(20, tas), Segment(15, tas, 0.0, math.radians(5)),
            Segment(quarter, tas, rate), Segment(25, tas * 1.1), Segment(quarter, tas, rate),
            Segment(20, tas, 0.0, math.radians(-4)), Segment(quarter, tas, rate),
            Segment(25, tas * 0.9), Segment(quarter, tas, -rate), Segment(20, tas)]
    return legs


__all__ = ["Noise", "Segment", "SyntheticFlight", "circuit", "kinematic_flight", "run_pipeline"]
