"""Heading from an air-velocity direction in banked flight: the zero-sideslip constraint.

§2.7 (and the GNSS-course heading, and the cross-track wind) take the body heading Ψ
as the direction of the horizontal air velocity, Ψ = atan2(V_E, V_N). That holds only
wings level. The air velocity lies in the body x–z plane (no sideslip: a coordinated
flight), and with a bank Φ and an angle of attack the body z axis leans sideways,
so the horizontal air velocity points off the nose by about atan(tanΦ·sinΘ) ≈ α·sinΦ
in a level turn (Θ ≈ α·cosΦ there): toward the outside of the turn, 3–9° in a
35–50° bank at α 5–8°, the same sign all round a loiter, so it does not average out.

The exact form (derived here, not in Kosacki & Tomczyk): the body y axis in NED,
y_b = (−cosΦ sinΨ + sinΦ sinΘ cosΨ, cosΦ cosΨ + sinΦ sinΘ sinΨ, sinΦ cosΘ)
(ZYX Euler angles), is perpendicular to the air velocity a = (a_N, a_E, a_D):
y_b·a = 0, i.e. A cosΨ + B sinΨ + C = 0 with

    A = sinΦ sinΘ a_N + cosΦ a_E,  B = sinΦ sinΘ a_E − cosΦ a_N,  C = sinΦ cosΘ a_D,

so Ψ = atan2(B, A) + acos(−C / √(A² + B²)); the + branch is the one with the nose
forward (Φ = Θ = 0 gives atan2(a_E, a_N)). Vertical wind is taken as zero (a_D is
the GNSS vertical velocity). ``tests/test_sideslip_heading.py`` checks it against
air velocities built from body-frame attitudes with an angle of attack.
"""

from __future__ import annotations

import math
from typing import Optional, Tuple


def body_y_axis_ned(roll: float, pitch: float, heading: float) -> Tuple[float, float, float]:
    """The body y axis (right wing) in NED for ZYX Euler angles (rad)."""
    sf, cf = math.sin(roll), math.cos(roll)
    st, ct = math.sin(pitch), math.cos(pitch)
    sp, cp = math.sin(heading), math.cos(heading)
    return (-cf * sp + sf * st * cp, cf * cp + sf * st * sp, sf * ct)


def zero_sideslip_heading(air_n: float, air_e: float, air_d: float,
                          roll: Optional[float], pitch: Optional[float]) -> float:
    """The body heading Ψ (rad) at which the air velocity (m/s, NED) has no body-y
    component (module doc); the horizontal direction atan2(a_E, a_N) without a
    roll/pitch, or where the constraint has no forward solution (|C| > √(A²+B²))."""
    track = math.atan2(air_e, air_n)
    if roll is None or pitch is None:
        return track
    sf, cf = math.sin(roll), math.cos(roll)
    st, ct = math.sin(pitch), math.cos(pitch)
    a = sf * st * air_n + cf * air_e
    b = sf * st * air_e - cf * air_n
    c = sf * ct * air_d
    r = math.hypot(a, b)
    if r <= abs(c) or r < 1e-6:
        return track
    return math.atan2(b, a) + math.acos(-c / r)


def heading_slope_per_roll(roll: Optional[float], pitch: Optional[float]) -> float:
    """|∂Ψ/∂Φ| of the correction in level flight, sinΘ / (cos²Φ (1 + tan²Φ sin²Θ)):
    how a roll error moves the corrected heading (for its σ)."""
    if roll is None or pitch is None:
        return 0.0
    cf, st = math.cos(roll), math.sin(pitch)
    if abs(cf) < 1e-3:
        return 0.0
    tf = math.tan(roll)
    return abs(st) / (cf * cf * (1.0 + tf * tf * st * st))
