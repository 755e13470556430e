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
    body components of NED down), else zero (``compensate_filtered`` off), else the
    bias-corrected gyro (``rate_mean()``: its mean over [t − 2τ, t] when τ > 0).

    Zero in a GNSS outage (no track rate), not the heading rate ψ̇ of eq. (22): ω × v
    multiplies the rate by the position EKF's body velocity, which dead-reckons in an
    outage (37-51 m/s wrong after 100 s), so the term pushed the attitude off by more
    than the centripetal force it removed (px4_highrate 150 s, gps:loss@20:150: EKF
    roll RMS 20-60 s 3.40° with ψ̇·v, 1.70° with zero; 120-150 s 2.60° / 0.92°). The
    centripetal force of a turn in an outage is kept out of eq. (17) by its χ²
    innovation gate (``att_accel_gate_nis``) instead, which alone gave the same
    figures as gate + ψ̇ term on the 15 s outage in a turn (review21c, issue H4)."""
    if delay_s > 0.0 and track_rate_rad_s is not None:
        sr, cr, sp, cp, _ = ekf.euler_rate_matrix()
        chi = track_rate_rad_s
        return (-chi * sp, chi * sr * cp, chi * cr * cp)
    if delay_s > 0.0 and not compensate_filtered:
        return (0.0, 0.0, 0.0)  # filtered accel: the smooth tangential term only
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
