"""Small attitude helpers on plain floats (faster than numpy for 3-vectors).

Conventions: quaternions are ``(w, x, y, z)`` rotating body FRD vectors into NED
(``v_n = q ⊗ v_b ⊗ q*``); Euler angles are the aerospace Z-Y-X sequence
(yaw ψ, pitch θ, roll φ), the same angles as thesis eq. (14).
"""

from __future__ import annotations

import math
from typing import Tuple

from ..physics import TWO_PI, wrap_pi

# TWO_PI and wrap_pi are re-exported: attitude.py and component.py import them from here
__all__ = ["TWO_PI", "wrap_pi", "quat_mul", "quat_conj", "quat_conj_mul", "quat_normalize", "quat_from_rotvec", "quat_from_euler",
           "euler_from_quat", "dcm_body_to_ned", "dcm_from_quat", "propagate_euler", "quat_mul_rotvec"]

Quat = Tuple[float, float, float, float]


def quat_mul(a: Quat, b: Quat) -> Quat:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def quat_conj_mul(a: Quat, b: Quat) -> Quat:
    """``quat_mul(quat_conj(a), b)`` in one call (the same arithmetic)."""
    aw, ax, ay, az = a
    ax, ay, az = -ax, -ay, -az
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def quat_conj(q: Quat) -> Quat:
    return (q[0], -q[1], -q[2], -q[3])


def quat_normalize(q: Quat) -> Quat:
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if not n > 0.0:
        return (1.0, 0.0, 0.0, 0.0)
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def quat_from_rotvec(rx: float, ry: float, rz: float) -> Quat:
    """Exact quaternion of the body-frame rotation vector ``r`` (rad)."""
    angle = math.sqrt(rx * rx + ry * ry + rz * rz)
    if angle < 1e-12:
        return quat_normalize((1.0, 0.5 * rx, 0.5 * ry, 0.5 * rz))
    s = math.sin(0.5 * angle) / angle
    return (math.cos(0.5 * angle), rx * s, ry * s, rz * s)


def quat_mul_rotvec(q: Quat, rx: float, ry: float, rz: float) -> Quat:
    """``quat_normalize(quat_mul(q, quat_from_rotvec(rx, ry, rz)))`` in one call, with
    the same arithmetic (the gyro propagation of every IMU sample)."""
    angle = math.sqrt(rx * rx + ry * ry + rz * rz)
    if angle < 1e-12:
        return quat_normalize(quat_mul(q, quat_from_rotvec(rx, ry, rz)))
    s = math.sin(0.5 * angle) / angle
    bw, bx, by, bz = math.cos(0.5 * angle), rx * s, ry * s, rz * s
    aw, ax, ay, az = q
    w = aw * bw - ax * bx - ay * by - az * bz
    x = aw * bx + ax * bw + ay * bz - az * by
    y = aw * by - ax * bz + ay * bw + az * bx
    z = aw * bz + ax * by - ay * bx + az * bw
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0.0:
        return (1.0, 0.0, 0.0, 0.0)
    return (w / n, x / n, y / n, z / n)


def quat_from_euler(roll: float, pitch: float, yaw: float) -> Quat:
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def euler_from_quat(q: Quat) -> Tuple[float, float, float]:
    """(roll, pitch, yaw) with roll, yaw in (-π, π] and pitch in [-π/2, π/2]."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sin_pitch = 2.0 * (w * y - z * x)
    pitch = math.asin(max(-1.0, min(1.0, sin_pitch)))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def dcm_body_to_ned(roll: float, pitch: float, yaw: float):
    """C_b^n of thesis eq. (14) as nested tuples (rows)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return ((cp * cy, -cr * sy + sr * sp * cy, sr * sy + cr * sp * cy),
            (cp * sy, cr * cy + sr * sp * sy, -sr * cy + cr * sp * sy),
            (-sp, sr * cp, cr * cp))


def dcm_from_quat(q: Quat):
    """C_b^n of a unit quaternion as nested tuples (rows): ``dcm_body_to_ned`` of its
    Euler angles to rounding, without their sines and cosines."""
    w, x, y, z = q
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    return ((1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)),
            (2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)),
            (2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)))


def propagate_euler(roll: float, pitch: float, yaw: float,
                    rx: float, ry: float, rz: float) -> Tuple[float, float, float]:
    """Euler angles after the body rotation ``r = (ω - b)·T``.

    This is the exact solution of the kinematics that eq. (16) integrates with one
    forward-Euler step; computed through a quaternion so that it stays finite at
    θ = ±90° (where the tan θ / sec θ terms of eq. (16) are unbounded).
    """
    q = quat_mul(quat_from_euler(roll, pitch, yaw), quat_from_rotvec(rx, ry, rz))
    return euler_from_quat(q)
