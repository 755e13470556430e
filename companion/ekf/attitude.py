"""Attitude EKF of the dual-structure estimator (thesis ch. 5 §2.1.2.1, eq. 15-19).

State (eq. 15): ``x = [φ, θ, ψ, b_gx, b_gy, b_gz]``; control: the gyro rates
``u = ω_ib^b``. The bias estimate is fed back to the gyro input (Fig. 4): every
prediction uses ``ω - b``.

Prediction (eq. 16): ``Θ̇ = E(φ, θ)·(ω - b)``, ``ḃ = 0``. The state is propagated
with the *exact* rotation ``(ω - b)·T`` composed through a quaternion (equal to
eq. 16 to first order, finite at θ = ±90°); the covariance uses the Jacobian of
eq. (16) with ``cos θ`` floored at ``cos(euler_jacobian_max_pitch_deg)`` so that
tan θ / sec θ cannot blow up in a steep manoeuvre.

Accelerometer measurement (eq. 17): the thesis writes the expected reading in g as
``[-sin θ, sin φ cos θ, cos φ cos θ]``, i.e. with the sensor's z axis up. With the
project's FRD convention (specific force at rest level = (0, 0, -g)) the physically
correct form is ``h = [sin θ, -sin φ cos θ, -cos φ cos θ]``, which is what ch. 8
eq. (8.3) prints (its third row "-cos φ sin θ" is a typo for "-cos φ cos θ"; the
vector must have unit norm). We measure the *direction* ``f/‖f‖``: the norm carries
no attitude information and the dynamics detector (eq. 20) has already checked it
against 1 g, so the 50 mg of A.2 act as direction noise.

GNSS heading measurement (eq. 18-19): ``ψ_GNSS = atan2(V_E, V_N)`` against ``h = ψ``,
residual wrapped to (-π, π], used only above 3 m/s ground speed. With
``att_course_bias_state`` (issue 13) the course's offset from the heading (the crab
angle asin(w_⊥/V), which eq. 18 leaves out) is state 6, ``h = ψ + c``: in a turn the
crab changes with the heading, so c's variance grows by σ_k² per radian turned
(σ_k ≈ |w|/V, the largest dc/dψ), and the GNSS-gravity update, which sees ψ itself
in a turn, tells ψ from c. Without it the change of the crab through a turn is read
as a z-gyro bias (JSBSim 30° turn: b_gz 0.01 → 0.53 °/s), which a bank turns into
pitch (θ̇ = q cos φ − r sin φ, eq. 16).

Filter mechanics: :class:`filterpy.kalman.ExtendedKalmanFilter` holds ``x``/``P`` and
does the updates (``update`` with Jacobian/measurement functions; ``y``, ``S``, ``SI``).
The prediction is written out (issue 15): filterpy's ``predict`` is the same
``P = F P Fᵀ + Q`` (kept bit for bit) plus two copies of the prior nobody reads, and
the Jacobian is filled into a preallocated F instead of a new ``np.eye`` per step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from ..physics import G0
from .accel_gravity import GateTimeout, accel_H, accel_h
from .config import EkfConfig
from .gnss_gravity import gravity_yaw_consider
from .gravity_jacobian import gravity_h_jacobian_analytic
from .kalman_forms import inverse, joseph_update, largest_eigenvalue_2x2, nis
from .rotations import euler_from_quat, quat_from_rotvec, quat_mul, wrap_pi
from .state_trig import StateTrig

DEG = math.pi / 180.0


@dataclass
class Innovation:
    """One measurement update: what the health monitor reads."""

    time_s: float
    innovation: tuple
    nis: float
    dof: int

    def as_dict(self) -> dict:
        return {"time_s": self.time_s, "innovation": self.innovation,
                "nis": self.nis, "dof": self.dof}


def _heading_residual(a, b):
    return np.array([[wrap_pi(float(a[0, 0]) - float(b[0, 0]))]])


class AttitudeEkf:
    """Euler-angle + gyro-bias EKF (eq. 15-19); time comes from the caller's dt."""

    def __init__(self, config: EkfConfig = EkfConfig()) -> None:
        self.config = config
        self._q_angle = (config.att_q_angle_deg * DEG) ** 2
        self._q_bias = config.att_q_bias_rad_s ** 2
        self._r_accel = np.eye(3) * (config.att_r_accel_mg * 1e-3) ** 2
        self._p0_angle = (config.att_p0_angle_deg * DEG) ** 2
        self.accel_gate = GateTimeout(config.att_accel_gate_timeout_s, config.att_accel_gate_timeout_count,
                                      config.att_accel_gate_timeout_max_turn_deg_s * DEG)
        self.turn_rate = 0.0
        self._r_gravity_accel = np.eye(3) * config.att_gnss_gravity_r_accel_m_s2 ** 2
        self._r_heading = np.array([[(config.att_r_heading_deg * DEG) ** 2]])
        self._cos_floor = math.cos(config.euler_jacobian_max_pitch_deg * DEG)
        self._trig = StateTrig(self._cos_floor)
        #: states 6-7: wind north/east (config att_wind_states); else state 6: the
        #: course's bias against the heading (crab angle, att_course_bias_state)
        self.i_crab = 6 if config.att_course_bias_state and not config.att_wind_states else None
        self.n = 8 if config.att_wind_states else (7 if self.i_crab else 6)
        self._filter = ExtendedKalmanFilter(dim_x=self.n, dim_z=3)
        self._extra_q = ([config.att_q_wind_m_s ** 2] * 2 if config.att_wind_states
                         else [math.radians(config.att_course_bias_q_deg) ** 2] * (self.n - 6))
        self._extra_p0 = ([config.att_p0_wind_m_s ** 2] * 2 if config.att_wind_states
                          else [math.radians(config.att_course_bias_p0_deg) ** 2] * (self.n - 6))
        self._crab_per_turn = config.att_course_bias_per_turn ** 2
        self._extra_diag = tuple(enumerate(self._extra_q, 6))  # (index, q) of states 6-7
        self._zero_tail = (0.0,) * (self.n - 3)
        self._F = np.eye(self.n)  # rows 0-2 rewritten per prediction; the rest stays I
        self._Q = np.zeros((self.n, self.n))  # Q = diag(q)·T (+ extras), refilled per prediction
        self._I = np.eye(self.n)
        self._masks = {}  # gain masks of _masked_update, per state tuple
        self._H_heading = None
        self._bias_key = (-1, None, None)
        self.initialized = False
        self.heading_initialized = False
        #: bumped by every change of the state (cache key for derived values)
        self.revision = 0
        self.last_accel: Optional[Innovation] = None
        self.last_heading: Optional[Innovation] = None
        self.last_gravity: Optional[Innovation] = None

    # ------------------------------------------------------------------ state
    @property
    def roll(self) -> float:
        return float(self._filter.x[0, 0])

    @property
    def pitch(self) -> float:
        return float(self._filter.x[1, 0])

    @property
    def yaw(self) -> float:
        return float(self._filter.x[2, 0])

    @property
    def bias(self) -> tuple:
        x = self._filter.x
        key = self._bias_key  # read per IMU sample: cached per state revision (and array)
        if key[0] == self.revision and key[2] is x:
            return key[1]
        b = (float(x[3, 0]), float(x[4, 0]), float(x[5, 0]))
        self._bias_key = (self.revision, b, x)
        return b

    @property
    def P(self) -> np.ndarray:
        return self._filter.P

    def state(self) -> tuple:
        return tuple(self._filter.x[:, 0].tolist())

    def angles(self) -> tuple:
        """(φ, θ, ψ) as floats, read in one call."""
        return tuple(self._filter.x[:3, 0].tolist())

    def copy_state_from(self, other: "AttitudeEkf") -> None:
        self._filter.x = other._filter.x.copy()
        self._filter.P = other._filter.P.copy()
        self.initialized = other.initialized
        self.heading_initialized = other.heading_initialized
        self.revision += 1

    def initialize(self, specific_force: Sequence[float], yaw: float = 0.0,
                   bias: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """Level on the accelerometer (roll/pitch from gravity); yaw unknown until
        the first GNSS heading unless given."""
        fx, fy, fz = specific_force
        roll = math.atan2(-fy, -fz)
        pitch = math.atan2(fx, math.hypot(fy, fz))
        cfg = self.config
        self._filter.x = np.array([[roll], [pitch], [wrap_pi(yaw)],
                                   [bias[0]], [bias[1]], [bias[2]]] + [[0.0]] * (self.n - 6),
                                  dtype=float)
        p_angle = (cfg.att_p0_angle_deg * DEG) ** 2
        p_bias = (cfg.att_p0_bias_deg_s * DEG) ** 2
        self._filter.P = np.diag([p_angle, p_angle, math.pi ** 2, p_bias, p_bias, p_bias]
                                 + self._extra_p0)
        self.initialized = True
        self.heading_initialized = False
        self.revision += 1

    # ------------------------------------------------------------- prediction
    def euler_rate_matrix(self):
        """E(φ, θ) of eq. (16) with cos θ floored (see module doc)."""
        return self._trig.terms(self._filter.x[:2, 0].tolist())

    def quat(self) -> tuple:
        """q(Θ) of the state (``rotations.quat_from_euler``; state_trig.py)."""
        return self._trig.quat(self._filter.x[:3, 0].tolist())

    def _euler_rate_terms(self, roll: float, pitch: float):
        sr, cr = math.sin(roll), math.cos(roll)
        cp = math.cos(pitch)
        if abs(cp) < self._cos_floor:
            cp = math.copysign(self._cos_floor, cp if cp != 0.0 else 1.0)
        sp = math.sin(pitch)
        tp = sp / cp
        return sr, cr, sp, cp, tp

    def heading_rate(self, gyro: Sequence[float]) -> float:
        """ψ̇ of eq. (22) from bias-corrected gyro rates."""
        state = self._filter.x[:6, 0].tolist()
        q = gyro[1] - state[4]
        r = gyro[2] - state[5]
        sr, cr, _, cp, _ = self._trig.terms(state)
        return (q * sr + r * cr) / cp

    def predict(self, gyro: Sequence[float], dt: float, q_extra: float = 0.0) -> None:
        """Time update with the gyro rates as control (eq. 16); ``q_extra`` (rad²)
        is added to each angle's process noise (the unknown rate path between
        low-rate samples, see DelayedAttitudeEstimator.step)."""
        f = self._filter
        x = f.x
        # the state as floats in one call (the same doubles as x[i, 0], read faster)
        state = x[:6, 0].tolist()
        roll, pitch, yaw, bx, by, bz = state
        p = gyro[0] - bx
        q = gyro[1] - by
        r = gyro[2] - bz
        sr, cr, sp, cp, tp = self._trig.terms(state)  # (once per state: state_trig.py)
        qs_rc = q * sr + r * cr
        qc_rs = q * cr - r * sr
        sec = 1.0 / cp
        self.turn_rate = qs_rc * sec  # ψ̇, eq. (22): read by the eq. 17 gate's timeout
        # Jacobian of eq. (16): A = ∂Θ̇/∂x; F = I + A·T.
        # (element by element, cheaper than one nested sequence; the 0/1 entries stay)
        F = self._F  # bias and wind: random walks (identity rows)
        F[0, 0], F[0, 1], F[0, 3], F[0, 4], F[0, 5] = (
            1.0 + qc_rs * tp * dt, qs_rc * sec * sec * dt, -dt, -sr * tp * dt, -cr * tp * dt)
        F[1, 0], F[1, 4], F[1, 5] = -qs_rc * dt, -cr * dt, sr * dt
        F[2, 0], F[2, 1], F[2, 4], F[2, 5] = (
            qc_rs * sec * dt, qs_rc * sp * sec * sec * dt, -sr * sec * dt, -cr * sec * dt)
        # Q = Q_base·T (+ extras) on its diagonal, element by element (its zeros stay)
        Q = self._Q
        q_angle = self._q_angle * dt
        if q_extra > 0.0:
            q_angle += q_extra
        Q[0, 0] = Q[1, 1] = Q[2, 2] = q_angle
        Q[3, 3] = Q[4, 4] = Q[5, 5] = self._q_bias * dt
        for i, q_i in self._extra_diag:
            Q[i, i] = q_i * dt
        if self.i_crab is not None:
            # the crab angle changes with the heading (asin(w_⊥/V) turns with ψ):
            # variance σ_k² per radian turned (config att_course_bias_per_turn)
            Q[self.i_crab, self.i_crab] += self._crab_per_turn * abs(qs_rc * sec) * dt
        # the state: the exact rotation (module doc); the covariance: filterpy's form
        # (propagate_euler from the state's cached q(Θ); the new q seeds the cache)
        q_new = quat_mul(self._trig.quat(state), quat_from_rotvec(p * dt, q * dt, r * dt))
        roll, pitch, yaw = euler_from_quat(q_new)
        P = np.dot(F, f.P).dot(F.T)
        P += Q  # (in place: the same sums as ``+ Q``, one array fewer)
        f.P = P
        f.F, f.Q = F, Q  # kept readable, as filterpy's predict leaves them
        # _normalize on the floats: |pitch| ≤ π/2 after the quaternion (asin), so only
        # the wraps of φ and ψ remain
        self.revision += 1
        x[0, 0] = roll = wrap_pi(roll)
        x[1, 0] = pitch
        x[2, 0] = yaw = wrap_pi(yaw)
        self._trig.seed([roll, pitch, yaw], q_new)  # ±q(Θ) to rounding (tolerance identity)
        self._bias_key = (self.revision, (bx, by, bz), x)  # the bias is not predicted

    # ----------------------------------------------------------------- updates
    def update_accel(self, specific_force: Sequence[float], time_s: float = 0.0,
                     gate_nis: float = 0.0) -> Optional[Innovation]:
        """Update with the gravity direction (eq. 17); None past ``gate_nis`` (config)."""
        fx, fy, fz = specific_force
        norm = math.sqrt(fx * fx + fy * fy + fz * fz)
        if not norm > 1e-3:
            return None
        z = np.array([[fx / norm], [fy / norm], [fz / norm]])
        f = self._filter
        if gate_nis > 0.0 and nis(f.P, accel_H(f.x), z - accel_h(f.x), self._r_accel) > gate_nis:
            if not self.accel_gate.rejected(time_s, abs(self.turn_rate)):
                return None
            f.P[:2, :2] += self._p0_angle * np.eye(2)  # the gate's timeout (accel_gravity.py)
            if nis(f.P, accel_H(f.x), z - accel_h(f.x), self._r_accel) > gate_nis:
                return None
        self.accel_gate.accepted()
        f.update(z, accel_H, accel_h, R=self._r_accel)
        self._normalize()
        self.last_accel = self._innovation(time_s)
        return self.last_accel

    def _heading_h(self, x):
        return np.array([[x[2, 0] + (x[self.i_crab, 0] if self.i_crab else 0.0)]])

    def _heading_H(self, x):
        H = np.zeros((1, x.shape[0]))
        H[0, 2] = 1.0
        if self.i_crab:
            H[0, self.i_crab] = 1.0
        return H

    def heading_usable(self) -> bool:
        return abs(math.cos(self.pitch)) >= self._cos_floor

    def update_heading(self, heading: float, time_s: float = 0.0) -> Optional[Innovation]:
        """Measurement update with the GNSS-velocity heading (eq. 17-18).

        The first heading seen sets ψ directly (the initial yaw is unknown, a
        180° error is outside any linearisation)."""
        if not self.heading_usable():
            return None
        f = self._filter
        if not self.heading_initialized:
            f.x[2, 0] = wrap_pi(heading - (f.x[self.i_crab, 0] if self.i_crab else 0.0))
            P = f.P
            P[2, :] = 0.0
            P[:, 2] = 0.0
            P[2, 2] = self._r_heading[0, 0]
            if self.i_crab is not None:  # ψ = course − c: c's uncertainty is ψ's too
                c = self.i_crab
                P[2, 2] += P[c, c]
                P[2, c] = P[c, 2] = -P[c, c]
            self.heading_initialized = True
            self.revision += 1
            return None
        if self.i_crab is not None:
            x = f.x
            y = np.array([[wrap_pi(heading - float(x[2, 0] + x[self.i_crab, 0]))]])  # _heading_h
            self._H_heading = self._heading_H(x) if self._H_heading is None else self._H_heading
            self._masked_update(self._H_heading, y, self._r_heading,
                                None if self.config.heading_aids_tilt else (2, 5, self.i_crab))
        elif self.config.heading_aids_tilt:
            f.update(np.array([[heading]]), self._heading_H, self._heading_h,
                     R=self._r_heading, residual=_heading_residual)
        else:
            self._update_heading_partial(heading)
        self._normalize()
        self.last_heading = self._innovation(time_s)
        return self.last_heading

    def _update_heading_partial(self, heading: float) -> None:
        """Scalar heading update whose gain is zero outside ψ and b_gz.

        A suboptimal gain needs the Joseph form ``P = (I-KH) P (I-KH)ᵀ + K R Kᵀ``,
        which filterpy's ``update`` uses but cannot be told to mask the gain, so
        this one update is written out (it is scalar: no matrix inverse)."""
        f = self._filter
        B = f.P[:, 2:3]  # P Hᵀ with H = e_ψ
        S = B[2:3] + self._r_heading
        SI = 1.0 / S
        y = np.array([[wrap_pi(heading - f.x[2, 0])]])
        f.x, f.P = joseph_update(f.x, f.P, B, S, SI, y, self._gain_mask((2, 5)))
        f.y, f.S, f.SI = y, S, SI

    def update_gnss_gravity(self, f_body: Sequence[float], w_ned: Sequence[float], cov_ned,
                            time_s: float = 0.0, gate_nis: float = 0.0,
                            dt: float = 0.0) -> Optional[Innovation]:
        """Measurement update with eq. (2) of :mod:`companion.ekf.gnss_gravity`:
        the mean specific force over a GNSS interval (body frame at the state's
        instant) against ``C_n^b(Θ)·w^n``, ``w^n = Δv/Δt - g^n`` (eq. 17 with the
        inertial acceleration kept, as in eq. 13). ``cov_ned``: 3×3 noise of w^n;
        the accelerometer's share (``att_gnss_gravity_r_accel_m_s2``) is added in
        the body frame, and the unestimated yaw error along ``∂h/∂ψ`` (Schmidt
        consider term over the GNSS interval ``dt``, ``gnss_gravity.gravity_yaw_consider``).
        Jacobian in closed form (three angles; gravity_jacobian.py). Rejected (None) when the NIS
        exceeds ``gate_nis`` (> 0)."""
        f = self._filter
        x = f.x
        dcm, h, (hr, hp, hy) = gravity_h_jacobian_analytic(*x[:3, 0].tolist(), w_ned)
        z = self._zero_tail  # H in one array call (its columns past the angles are 0)
        H = np.array(((hr[0], hp[0], hy[0], *z), (hr[1], hp[1], hy[1], *z), (hr[2], hp[2], hy[2], *z)))
        c = np.array(dcm)
        R = c.T @ np.asarray(cov_ned, float) @ c + self._r_gravity_accel
        R = R + gravity_yaw_consider(hy, dt, self.config)
        innovation = (f_body[0] - h[0], f_body[1] - h[1], f_body[2] - h[2])
        y = np.array(innovation).reshape(3, 1)
        B = f.P @ H.T
        S = H @ B + R
        SI = np.linalg.inv(S)
        nis = float((y.T @ SI @ y)[0, 0])
        if gate_nis > 0.0 and nis > gate_nis:
            return None
        # ψ and b_gz (and c) stay with the heading measurement unless aids_yaw (Joseph form)
        mask = None if self.config.att_gnss_gravity_aids_yaw else self._gain_mask(
            tuple(i for i in range(self.n) if i not in (2, 5, self.i_crab)))
        f.x, f.P = joseph_update(f.x, f.P, B, S, SI, y, mask)  # (kalman_forms.py)
        f.y, f.S, f.SI = y, S, SI
        self._normalize()
        self.last_gravity = Innovation(time_s, innovation, nis, 3)
        return self.last_gravity

    def set_attitude(self, roll: float, pitch: float, yaw: float, sigma_tilt: float,
                     sigma_yaw: float, bias: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """Initialise to a known attitude with its 1-σ (TRIAD start, issue 13)."""
        cfg = self.config
        self._filter.x = np.array([[roll], [pitch], [wrap_pi(yaw)], [bias[0]], [bias[1]], [bias[2]]]
                                  + [[0.0]] * (self.n - 6), dtype=float)
        p_bias = (cfg.att_p0_bias_deg_s * DEG) ** 2
        self._filter.P = np.diag([sigma_tilt ** 2, sigma_tilt ** 2, sigma_yaw ** 2, p_bias, p_bias, p_bias]
                                 + self._extra_p0)
        self.initialized = True
        self.heading_initialized = True
        self.revision += 1

    @property
    def wind_ne(self) -> Optional[tuple]:
        """Wind (north, east) m/s and its 1-σ (largest axis), or None without wind states."""
        if self.n < 8:
            return None
        x = self._filter.x
        return float(x[6, 0]), float(x[7, 0]), self._wind_sigma(self._filter.P)

    @staticmethod
    def _wind_sigma(P) -> float:
        """1-σ of the wind along its worst-known axis."""
        return math.sqrt(max(largest_eigenvalue_2x2(P, 6), 0.0))

    def update_air_velocity(self, vel_ne: Sequence[float], airspeed_h: float,
                            time_s: float = 0.0) -> Optional[Innovation]:
        """GNSS horizontal velocity with the wind states (air-relative eq. 18).

        While the wind's 1-σ is above ``att_wind_release_m_s`` it is learned from the
        heading-free wind triangle ``‖v − w‖ = V_h`` (a circle fit: one straight leg
        fixes only the along-track wind, turns fix the rest) and ψ, b_gz take the
        track as in eq. (18): a free wind must not absorb the heading innovations
        the z gyro bias needs. Then the measurement is ``h = V_h·[cos ψ, sin ψ] + w``
        with the gain masked to ψ, b_gz and the wind (as for the heading with
        ``heading_aids_tilt`` off), noise ``att_r_airspeed_m_s`` along the track and
        V_h·``att_r_heading_deg`` across it (the A.2 heading noise). Joseph form."""
        if self.n < 8 or not self.heading_usable():
            return None
        track = math.atan2(vel_ne[1], vel_ne[0])
        if not self.heading_initialized:
            return self.update_heading(track, time_s)
        f = self._filter
        x, P = f.x, f.P
        if self._wind_sigma(P) > self.config.att_wind_release_m_s:
            a = np.array([vel_ne[0] - x[6, 0], vel_ne[1] - x[7, 0]])
            norm = float(np.hypot(a[0], a[1]))
            if norm > 1.0:
                H = np.zeros((1, self.n))
                H[0, 6:8] = -a / norm
                y = np.array([[airspeed_h - norm]])
                R = np.array([[self.config.att_r_airspeed_m_s ** 2]])
                self._masked_update(H, y, R, (6, 7))
            self.update_heading(track, time_s)
            return self.last_heading
        psi = x[2, 0]
        c, s_ = math.cos(psi), math.sin(psi)
        H = np.zeros((2, self.n))
        H[0, 2], H[1, 2] = -airspeed_h * s_, airspeed_h * c
        H[0, 6] = H[1, 7] = 1.0
        y = np.array([[vel_ne[0] - (airspeed_h * c + x[6, 0])],
                      [vel_ne[1] - (airspeed_h * s_ + x[7, 0])]])
        rot = np.array([[c, -s_], [s_, c]])
        R = rot @ np.diag([self.config.att_r_airspeed_m_s ** 2,
                           (airspeed_h * self.config.att_r_heading_deg * DEG) ** 2]) @ rot.T
        self._masked_update(H, y, R, None if self.config.heading_aids_tilt else (2, 5, 6, 7))
        self.last_heading = self._innovation(time_s)
        return self.last_heading

    def _masked_update(self, H, y, R, states) -> None:
        """Linearised update whose gain is zero outside ``states`` (None = all),
        Joseph form (valid for a suboptimal gain)."""
        f = self._filter
        B = f.P @ H.T
        S = H @ B + R
        SI = inverse(S)  # a 1×1 S: LAPACK's inverse is the correctly rounded 1/S, as 1/S
        mask = None if states is None else self._gain_mask(states)
        f.x, f.P = joseph_update(f.x, f.P, B, S, SI, y, mask)  # (kalman_forms.py)
        f.y, f.S, f.SI = y, S, SI
        self._normalize()

    def _gain_mask(self, states) -> np.ndarray:
        """n×1 of 1 at ``states``, 0 elsewhere (cached per tuple)."""
        mask = self._masks.get(states)
        if mask is None:
            mask = self._masks[states] = np.zeros((self.n, 1))
            mask[list(states), 0] = 1.0
        return mask

    # ----------------------------------------------------------------- helpers
    def _innovation(self, time_s: float) -> Innovation:
        f = self._filter
        y = f.y
        nis = float((y.T @ f.SI @ y)[0, 0])
        return Innovation(time_s, tuple(y[:, 0].tolist()), nis, y.shape[0])

    def _normalize(self) -> None:
        """Keep φ, ψ in (-π, π] and θ in [-π/2, π/2] (an update can push θ past
        ±90°; the equivalent Euler triple is then taken)."""
        self.revision += 1
        x = self._filter.x
        roll, pitch, yaw = x[:3, 0].tolist()  # (floats: the same doubles, no numpy scalars)
        if abs(pitch) > 0.5 * math.pi:
            pitch = wrap_pi(pitch)
            if abs(pitch) > 0.5 * math.pi:
                x[1, 0] = math.copysign(math.pi, pitch) - pitch
                roll += math.pi
                yaw += math.pi
            else:
                x[1, 0] = pitch
        x[0, 0] = wrap_pi(roll)
        x[2, 0] = wrap_pi(yaw)
