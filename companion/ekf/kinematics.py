"""The kinematic part of the specific force, removed before the gravity update.

Thesis eq. (13) writes the accelerometer as ``f = a^b + ω × v^b − g^b``; the dual
structure's eq. (17) takes ``f ≈ −g^b``. With ``EkfConfig.centripetal_compensation``
the gravity direction is ``f − (ω × v^b + V̇·v^b/‖v^b‖)``: centripetal from a rate,
tangential from the GNSS speed change.

Which rate: with a delay τ > 0 (pre-filtered accelerometer) the ω of the ω × v term
is the mean rate over [t-2τ, t]: centred on t-τ like the linear-phase pre-filter's
output and of comparable bandwidth, so the compensation does not add back the
high-frequency content (turbulence) that the pre-filter removed. With the GNSS
track rate χ̇ given, the rate is the path's, ω_path = χ̇·(body components of NED
down), instead of the gyro's. In a coordinated turn the two agree; in turbulence the
body oscillates about a nearly straight path (v̇_b = -ω × v_b cancels the gyro's
ω × v_b), so the gyro term adds a gust-sized error (simulated moderate turbulence,
250 Hz: EKF roll 90° RMS, diverged) while the track rate does not: issue 13,
docs/prefilter.md.
"""

from __future__ import annotations

import math
from typing import Sequence, Tuple

Vec3 = Tuple[float, float, float]


def compensation_rates(ekf, delay_s: float, track_rate_rad_s, rate_mean, gyro_now,
                       compensate_filtered: bool) -> Vec3:
    """(p, q, r) of the ω × v term: with a delayed (pre-filtered) accelerometer the
    ground track's rate χ̇ in body axes at the filter's attitude (ω_path = χ̇ times the
    body components of NED down), else (``compensate_filtered`` off) the same with
    the heading rate for χ̇ (below), else the bias-corrected gyro (``rate_mean()``:
    its mean over [t − 2τ, t] when τ > 0).

    Without a track rate (a GNSS outage: no fix for ``gnss_timeout_s``) the path
    rate is the heading rate ψ̇, eq. (22), of the delayed filter step's gyro
    (``gyro_now``: the state's own time, no extra history): in coordinated flight in
    a steady wind χ̇ ≈ ψ̇, and ψ̇ carries the body's roll/pitch oscillations in
    turbulence only through sinφ·q. Zero there (as before) let eq. (17) read the
    centripetal force of a turn as gravity: a 50 Hz flight in a 28° turn levelled
    to 10° within 0.2 s of accelerometer updates 5 s into an outage."""
    if delay_s > 0.0 and (track_rate_rad_s is not None or not compensate_filtered):
        sr, cr, sp, cp, _ = ekf.euler_rate_matrix()
        chi = track_rate_rad_s if track_rate_rad_s is not None else \
            ekf.heading_rate(gyro_now)
        return (-chi * sp, chi * sr * cp, chi * cr * cp)
    g = gyro_now if delay_s <= 0.0 else rate_mean()
    b = ekf.bias
    return (g[0] - b[0], g[1] - b[1], g[2] - b[2])


def remove_kinematic_acceleration(accel: Sequence[float], rates: Vec3,
                                  velocity_body: Sequence[float], speed_rate_m_s2: float) -> Vec3:
    """``f − ω × v − V̇·v/‖v‖`` (eq. 13's a^b and ω × v terms; no tangential term
    below 1 m/s, where the direction of v is noise)."""
    fx, fy, fz = accel
    p, q, r = rates
    u, v, w = velocity_body
    speed = math.sqrt(u * u + v * v + w * w)
    k = speed_rate_m_s2 / speed if speed > 1.0 else 0.0
    return (fx - (q * w - r * v + k * u), fy - (r * u - p * w + k * v), fz - (p * v - q * u + k * w))
