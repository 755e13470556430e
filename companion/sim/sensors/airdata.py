"""Air data: pitot-static system.

* Impact pressure from TAS and the local air (compressible, isentropic):
  q_c = P [(1 + 0.2 M^2)^3.5 - 1], M = TAS / a, a = sqrt(1.4 R T); at these speeds
  q_c ~ 1/2 rho TAS^2 within 1 %.
* Indicated (calibrated) airspeed as an autopilot computes it from q_c with
  sea-level density: IAS = sqrt(2 q_c / rho0)  (~ TAS sqrt(rho/rho0), the EAS).
* Static pressure through a first-order lag (tubing) with offset and noise; pressure
  altitude from the ISA troposphere formula; climb rate lagged with noise.
* Pitot failures: ``pitot_stuck`` freezes q_c; ``pitot_drift`` drifts it at ``rate``
  Pa/s from its value at the failure start (never below 0).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ...physics import R_AIR, RHO0, pressure_altitude_m as _pressure_altitude_m
from ..scenario import AirDataSection, Failure
from .common import first_order_lag


def impact_pressure(tas: np.ndarray, pressure_pa: np.ndarray, temperature_k: np.ndarray) -> np.ndarray:
    mach = tas / np.sqrt(1.4 * R_AIR * temperature_k)
    return pressure_pa * ((1.0 + 0.2 * mach ** 2) ** 3.5 - 1.0)


def pressure_altitude_m(p_pa: np.ndarray) -> np.ndarray:
    """ISA pressure altitude of each static pressure (:func:`companion.physics.pressure_altitude_m`)."""
    return np.array([_pressure_altitude_m(float(p)) for p in np.asarray(p_pa).ravel()],
                    dtype=float).reshape(np.shape(p_pa))


def ias_from_qc(qc_pa: np.ndarray) -> np.ndarray:
    return np.sqrt(2.0 * np.maximum(qc_pa, 0.0) / RHO0)


def simulate_airdata(trace, idx: np.ndarray, p: AirDataSection, rng: np.random.Generator,
                     failures: Sequence[Failure] = ()) -> dict:
    dt = trace.dt
    qc_all = impact_pressure(trace["tas"], trace["pressure_pa"], trace["temperature_k"])
    static_all = first_order_lag(trace["pressure_pa"], dt, p.static_lag_s)
    climb_all = first_order_lag(-trace["vd"], dt, p.climb_rate_lag_s)
    n = idx.size
    t = trace["t"][idx]
    qc = qc_all[idx] + p.diff_pressure_offset_pa + rng.normal(0.0, p.diff_pressure_noise_pa, n)
    for f in failures:
        if f.kind not in ("pitot_stuck", "pitot_drift"):
            continue
        on = (t >= f.start_s) & (t < (f.start_s + f.duration_s if f.duration_s else np.inf))
        if not on.any():
            continue
        k0 = int(np.searchsorted(trace["t"], f.start_s))
        frozen = qc_all[min(k0, trace.n - 1)] + p.diff_pressure_offset_pa
        if f.kind == "pitot_stuck":
            qc[on] = frozen + rng.normal(0.0, p.diff_pressure_noise_pa * 0.3, int(on.sum()))
        else:
            qc[on] = np.maximum(frozen + f.rate * (t[on] - f.start_s), 0.0) + rng.normal(
                0.0, p.diff_pressure_noise_pa, int(on.sum()))
    static = static_all[idx] + p.static_offset_pa + rng.normal(0.0, p.static_noise_pa, n)
    climb = climb_all[idx] + rng.normal(0.0, p.climb_rate_noise_m_s, n)
    temp_c = trace["temperature_k"][idx] - 273.15 + rng.normal(0.0, 0.1, n)
    return {
        "diff_pressure_pa": qc,
        "static_pressure_pa": static,
        "ias_m_s": ias_from_qc(qc),
        "pressure_alt_m": pressure_altitude_m(static),
        "climb_rate_m_s": climb,
        "temperature_c": temp_c,
    }
