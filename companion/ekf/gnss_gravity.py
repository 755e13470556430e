"""Gravity direction from the GNSS velocity increment and the specific force (issue 13).

Thesis ch. 5 §2.1.2 aids roll/pitch with the accelerometer (eq. 17) only while the
dynamics detector (eq. 20-22) finds ``f ≈ -g``; in a turn or a pull-up it simply
stops aiding. The single-structure model of eq. (13) keeps the inertial
acceleration in the measurement (``f = a^b - g^b``) but needs ``a^b`` from the
air data. Here ``a`` comes from the GNSS velocity instead, which makes the
measurement exact in any manoeuvre and needs no airspeed:

    v(t₂) - v(t₁) = ∫ C_b^n(t) f^b(t) dt + g^n·Δt                     (1)

(the navigation equation that eq. 23-26 integrate, written over one GNSS interval).
The gyro-propagated quaternion ``q_raw`` of the delayed estimator (Fig. 8.1) gives
``C_b^n(t) = C_r^n·C_b^r(t)`` with one unknown constant ``C_r^n``; integrating the
specific force in that "raw" frame, ``ΔF^r = ∫ C_b^r f^b dt`` (trapezoidal, at IMU
rate, sub-steps interpolated), eq. (1) becomes, at any instant ``t*`` whose
``q_raw`` is known (the delayed EKF's own time),

    (ΔF^b / Δt) = C_n^b(Θ(t*))·w^n,   w^n = Δv/Δt - g^n,   ΔF^b = C_r^b(t*)·ΔF^r   (2)

so no time alignment of ``f`` with the velocity-difference midpoint is needed: the
gyro carries every specific-force sample to the state's instant exactly (the usual
midpoint alignment is the first-order version of this; its error grows with the
rotation over Δt, 10° at 40°/s and 4 Hz). This is the eq. (17) measurement with
``-g^n`` replaced by ``w^n``: with w^n = (0, 0, -g) it is eq. (17) times g.

Noise of (2), per component in NED (m/s²): the velocity difference of two fixes,
``σ_a² = 2σ_v²/Δt²`` (σ_v: the fix's speed accuracy, else ``gnss_r_vel_m_s``; at
4-5 Hz and 0.1 m/s: 0.57/0.71 m/s²); where the receiver gives no vertical velocity
(GPS_RAW_INT) ``Δv_D`` is taken as 0 with ``gnss_gravity_r_vertical_m_s2``; plus
the accelerometer's bias and integration noise, isotropic in the body frame
(``gnss_gravity_r_accel_m_s2``). Differenced white velocity noise is anti-
correlated between consecutive increments (blue): treating it as white is
conservative for the slow attitude error (the sum of increments telescopes).
A GNSS latency (``gnss_delay_s``) shifts the interval on the IMU clock; with
``gnss_lag_estimate`` it is estimated in flight (:mod:`.gnss_lag`, off by default:
measured in docs/ekf.md "Course bias").

Also the first attitude (``triad``): from (2) with the body x axis along the
ground velocity (TRIAD, gravity primary), within a second of valid IMU + GNSS,
whatever the aircraft is doing.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from typing import Deque, List, Optional, Sequence, Tuple

import numpy as np

from ..physics import G0
from .gnss_lag import GnssLagEstimator
from .rotations import Quat, euler_from_quat


def quat_rotate(q: Quat, v: Sequence[float]) -> Tuple[float, float, float]:
    """``q ⊗ v ⊗ q*`` (body vector into the quaternion's reference frame)."""
    w, x, y, z = q
    vx, vy, vz = v
    # t = 2 q_vec × v ; v' = v + w t + q_vec × t
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty),
            vy + w * ty + (z * tx - x * tz),
            vz + w * tz + (x * ty - y * tx))


def quat_rotate_inverse(q: Quat, v: Sequence[float]) -> Tuple[float, float, float]:
    return quat_rotate((q[0], -q[1], -q[2], -q[3]), v)


class Increment:
    """One GNSS interval: mean specific force in the raw frame and w^n of eq. (2)."""

    __slots__ = ("time_s", "dt", "f_raw", "w_ned", "cov_ned", "velocity")

    def __init__(self, time_s, dt, f_raw, w_ned, cov_ned, velocity):
        self.time_s = time_s
        self.dt = dt
        self.f_raw = f_raw
        self.w_ned = w_ned
        self.cov_ned = cov_ned
        self.velocity = velocity


class GnssGravity:
    """Integrates ``ΔF^r`` and pairs it with GNSS velocity differences (eq. 1-2)."""

    #: GNSS intervals outside this are not used (a missed fix doubles Δt: fine;
    #: a long outage would integrate gyro drift into C_b^r), s
    MIN_DT_S = 0.1
    MAX_DT_S = 1.5

    def __init__(self, sigma_v_m_s: float, sigma_vertical_m_s2: float, lag_s: float = 0.0,
                 lag_estimator: Optional[GnssLagEstimator] = None) -> None:
        self.sigma_v = sigma_v_m_s
        self.sigma_vertical = sigma_vertical_m_s2
        #: the configured latency (gnss_delay_s), used until the estimator has one
        self.default_lag_s = lag_s
        self.lag_s = lag_s
        self.lag_estimator = lag_estimator
        self.reset()

    @classmethod
    def from_config(cls, config) -> "GnssGravity":
        est = None
        if config.gnss_lag_estimate:
            lo, step = config.gnss_lag_min_s, config.gnss_lag_step_s
            n = int(round((config.gnss_lag_max_s - lo) / step))
            est = GnssLagEstimator([lo + i * step for i in range(n + 1)],
                                   config.gnss_lag_memory_s, config.gnss_lag_min_information)
        return cls(config.gnss_r_vel_m_s, config.att_gnss_gravity_r_vertical_m_s2,
                   config.gnss_delay_s, est)

    def reset(self) -> None:
        self._times: List[float] = []
        self._cum: List[Tuple[float, float, float]] = []
        self._last_rotated: Optional[Tuple[float, float, float]] = None
        self._pending: Deque[tuple] = deque()
        self._previous: Optional[tuple] = None
        self.lag_s = self.default_lag_s
        if self.lag_estimator is not None:
            self.lag_estimator.reset()

    # ---------------------------------------------------------------- inputs
    def add_imu(self, time_s: float, dt: float, f_body: Sequence[float], q_raw: Quat) -> None:
        """Specific force at the end of a (sub-)step of ``dt``, with q_raw there."""
        r = quat_rotate(q_raw, f_body)
        if not self._times:
            self._times.append(time_s - dt)
            self._cum.append((0.0, 0.0, 0.0))
            self._last_rotated = r
        p = self._last_rotated
        c = self._cum[-1]
        self._times.append(time_s)
        self._cum.append((c[0] + 0.5 * (p[0] + r[0]) * dt, c[1] + 0.5 * (p[1] + r[1]) * dt,
                          c[2] + 0.5 * (p[2] + r[2]) * dt))
        self._last_rotated = r
        if len(self._times) > 4096:
            keep = bisect.bisect_left(self._times, time_s - 2.0 * self.MAX_DT_S)
            del self._times[:keep]
            del self._cum[:keep]

    def add_velocity(self, time_s: float, vel_ned: Sequence[Optional[float]],
                     sigma_v: Optional[float] = None) -> None:
        """A GNSS velocity (v_D may be None), valid at ``time_s - lag_s`` (the lag is
        applied when the interval is formed: it may be estimated meanwhile)."""
        t = time_s if self.lag_estimator is not None else time_s - self.lag_s
        if self._pending and t <= self._pending[-1][0]:
            return
        self._pending.append((t, tuple(vel_ned), sigma_v if sigma_v and sigma_v > 0 else self.sigma_v))
        if len(self._pending) > 32:
            self._pending.popleft()

    def increments(self, now_s: float) -> List[Increment]:
        """Intervals whose end the IMU integral now covers."""
        if not self._pending or (self.lag_estimator is None and self._pending[0][0] > now_s):
            return []  # the common case, asked at every IMU sample
        out = []
        # a negative candidate lag needs the IMU integral past the fix's time
        ahead = -min(float(self.lag_estimator.lags[0]), 0.0) if self.lag_estimator is not None else 0.0
        while self._pending and self._pending[0][0] + ahead <= now_s:
            cur = self._pending.popleft()
            prev, self._previous = self._previous, cur
            if prev is None or not self._times or prev[0] < self._times[0]:
                continue
            dt = cur[0] - prev[0]
            if not self.MIN_DT_S <= dt <= self.MAX_DT_S:
                continue
            v0, v1 = prev[1], cur[1]
            vertical = v0[2] is not None and v1[2] is not None
            dvd = (v1[2] - v0[2]) if vertical else 0.0
            w = ((v1[0] - v0[0]) / dt, (v1[1] - v0[1]) / dt, dvd / dt - G0)
            var_h = (prev[2] ** 2 + cur[2] ** 2) / (dt * dt)
            var_v = var_h if vertical else self.sigma_vertical ** 2
            lag = 0.0
            if self.lag_estimator is not None:
                est = self.lag_estimator
                if prev[0] - est.lags[-1] < self._times[0]:
                    continue
                est.update(cur[0], np.array([self._mean_f(prev[0] - a, cur[0] - a, dt) for a in est.lags]),
                           w, var_h, dt)
                lag = self.lag_s = est.lag_s if est.lag_s is not None else self.default_lag_s
            f_raw = self._mean_f(prev[0] - lag, cur[0] - lag, dt)
            out.append(Increment(cur[0] - lag, dt, f_raw, w, np.diag([var_h, var_h, var_v]),
                                 (v1[0], v1[1], v1[2] if vertical else 0.0)))
        return out

    def _mean_f(self, t0: float, t1: float, dt: float) -> Tuple[float, float, float]:
        f0, f1 = self._cum_at(t0), self._cum_at(t1)
        return tuple((f1[i] - f0[i]) / dt for i in range(3))

    def _cum_at(self, t: float) -> Tuple[float, float, float]:
        times, cum = self._times, self._cum
        i = bisect.bisect_left(times, t)
        if i <= 0:
            return cum[0]
        if i >= len(times):
            return cum[-1]
        t0, t1 = times[i - 1], times[i]
        a = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
        c0, c1 = cum[i - 1], cum[i]
        return tuple(c0[k] + a * (c1[k] - c0[k]) for k in range(3))


def gravity_yaw_consider(h_yaw, dt: float, config) -> np.ndarray:
    """Measurement-noise share of the unestimated yaw error in eq. (2), 3×3 (m/s²)².

    Eq. (2) predicts ``h(Θ) = C_n^b(φ, θ, ψ)·w^n``. In a turn ``w^n`` has a horizontal
    part (``g·tan φ`` in a coordinated turn), so ``h`` depends on ψ:
    ``δh = h_ψ·δψ``, ``h_ψ = ∂h/∂ψ``. The filter's ψ comes from the GNSS course
    (eq. 18), which differs from the heading by the crab angle and lags it in a
    turn — an error ``P_ψψ`` does not contain (the reason for
    ``att_yaw_consider_sigma_deg``). With the gain on ψ masked
    (``att_gnss_gravity_aids_yaw = false``) the part of the innovation that δψ
    explains is pushed into φ and θ: the tilt error in a turn is ``≈ −δψ·tan φ``,
    mostly pitch (simulated sweep, 10 Hz: EKF pitch error in turns against
    ``δψ·tan φ``: correlation −0.97, slope −0.75; 3.3° RMS in turns, 1.2° level).

    Schmidt's consider update: δψ is a parameter of variance ``σ_c²`` that is not
    estimated; it enters the innovation covariance, ``S = H P Hᵀ + R + h_ψ σ² h_ψᵀ``,
    so the gain shrinks only along the direction of the measurement a yaw error
    moves: nothing in level flight (``w^n ∥ g^n``, ``h_ψ = 0``), the cross-track
    direction in a bank. δψ is not white: it stays for a turn. N updates sharing one
    error ``e`` average to noise ``R/N + h_ψ σ_c² h_ψᵀ``; the same information from
    N updates treated as independent needs, per update,
    ``R + N·h_ψ σ_c² h_ψᵀ`` — so ``σ² = σ_c²·T_c/Δt`` with ``N = T_c/Δt`` updates
    over the error's correlation time ``T_c`` (``att_gnss_gravity_yaw_consider_deg``
    = 5° as the crab term, ``att_gnss_gravity_yaw_consider_time_s`` = 20 s ≈ one
    turn; at 4 Hz σ = 45°). Measured (docs/ekf.md): σ per update 0/5/45/90° gave
    simulated 10 Hz pitch 2.09/2.01/1.38/1.32°, real alfa_2hz median 2.36/2.26/2.14°
    (0/5/45). ``att_gnss_gravity_yaw_consider_deg = 0`` is the previous filter.
    """
    sigma = math.radians(config.att_gnss_gravity_yaw_consider_deg)
    n = max(config.att_gnss_gravity_yaw_consider_time_s / dt, 1.0) if dt > 0.0 else 1.0
    h = np.asarray(h_yaw, float).reshape(3, 1)
    return (sigma * sigma * n) * (h @ h.T)


def triad(f_body: Sequence[float], w_ned: Sequence[float],
          v_ned: Sequence[float]) -> Optional[Tuple[float, float, float]]:
    """Attitude (roll, pitch, yaw) with ``C_n^b w^n ∥ f^b`` exactly (primary) and the
    body x axis as close as possible to the ground velocity (secondary): TRIAD.
    None when the vectors are degenerate."""
    f = np.asarray(f_body, float)
    w = np.asarray(w_ned, float)
    v = np.asarray(v_ned, float)
    if np.linalg.norm(f) < 1.0 or np.linalg.norm(w) < 1.0 or np.linalg.norm(v[:2]) < 1.0:
        return None
    x = np.array([1.0, 0.0, 0.0])

    def frame(a, b):
        t1 = a / np.linalg.norm(a)
        t2 = np.cross(t1, b)
        n = np.linalg.norm(t2)
        if n < 1e-3:
            return None
        t2 /= n
        return np.column_stack([t1, t2, np.cross(t1, t2)])

    mb, mn = frame(f, x), frame(w, v)
    if mb is None or mn is None:
        return None
    c_bn = mn @ mb.T  # C_b^n: body triad onto the NED triad
    # quaternion from the DCM (Shepperd), then the project's Euler convention
    tr = np.trace(c_bn)
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = (0.25 * s, (c_bn[2, 1] - c_bn[1, 2]) / s, (c_bn[0, 2] - c_bn[2, 0]) / s,
             (c_bn[1, 0] - c_bn[0, 1]) / s)
    else:
        i = int(np.argmax(np.diag(c_bn)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = math.sqrt(1.0 + c_bn[i, i] - c_bn[j, j] - c_bn[k, k]) * 2.0
        qv = [0.0, 0.0, 0.0]
        qv[i] = 0.25 * s
        qv[j] = (c_bn[j, i] + c_bn[i, j]) / s
        qv[k] = (c_bn[k, i] + c_bn[i, k]) / s
        q = ((c_bn[k, j] - c_bn[j, k]) / s, qv[0], qv[1], qv[2])
    return euler_from_quat(q)
