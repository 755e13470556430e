"""Position/velocity EKF of the dual-structure estimator (ch. 5 §2.1.2.3, eq. 23-26).

State (eq. 23): ``x = [p^n (NED, m), v^b (body FRD, m/s), b_a (m/s²)]``; control:
the specific force ``f^b``, the attitude Θ (from the attitude EKF, cascaded) and the
anti-centrifugal term ACF (eq. 26) built from the bias-corrected gyro rates.

Transition (eq. 24). The printed matrix lost its position row and writes gravity as
``C_b^n [0 0 1]^T``; the physically correct body-frame kinematics, used here, are

    ṗ^n = C_b^n v^b
    v̇^b = (f^b - b_a) + C_n^b [0, 0, g]^T - ACF,   ACF = ω × v^b   (eq. 26)
    ḃ_a = 0

(eq. 26 prints ``ACF = -(v × ω)`` component by component, which is ``ω × v``.)
Measurements (eq. 25): GNSS position in local NED and the body-down velocity
``(C_n^b v^n_GNSS)_z``. During a GNSS outage the "perfect measurement" of zero
lateral and vertical body velocity (``v_y = v_z = 0``) keeps the accelerometer bias
and the velocity from running away.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from ..physics import G0
from .attitude import Innovation
from .config import EkfConfig
from .kalman_forms import inverse, joseph_update
from .rotations import dcm_body_to_ned


class _PosVelFilter(ExtendedKalmanFilter):
    """filterpy's EKF with a linear measurement; ``predict_to``/``update_linear`` are its
    ``predict``/``update`` with the same arithmetic, in the same order (so the same
    floats), minus the per-call copies nothing reads (``x_prior``, ``P_prior``,
    ``x_post``, ``P_post``, ``z``) and the Jacobian callbacks: they run at every fix."""

    def __init__(self) -> None:
        super().__init__(dim_x=9, dim_z=3)

    def predict_to(self, next_x: np.ndarray) -> None:
        """``ExtendedKalmanFilter.predict`` with ``x`` already propagated."""
        self.x = next_x
        F = self.F
        P = np.dot(F, self.P).dot(F.T)
        P += self.Q  # (in place: the same sums as ``+ Q``)
        self.P = P

    def update_linear(self, z: np.ndarray, H: np.ndarray, rows: slice, R: np.ndarray) -> None:
        """``ExtendedKalmanFilter.update`` (Joseph form) for ``h(x) = x[rows]`` = ``H x``."""
        P = self.P
        B = P[:, rows]  # P Hᵀ of the selecting H
        self.S = S = B[rows] + R
        if not np.isfinite(S).all():  # scipy's own check, without its input validation
            raise ValueError("array must not contain infs or NaNs")
        self.SI = inverse(S)
        self.y = np.subtract(z, self.x[rows])
        self.x, self.P = joseph_update(self.x, P, B, S, self.SI, self.y)  # (kalman_forms.py)
        self._log_likelihood = self._likelihood = self._mahalanobis = None


class PositionEkf:
    """Position/velocity/accelerometer-bias EKF driven by the attitude and aided by GNSS."""

    def __init__(self, config: EkfConfig = EkfConfig()) -> None:
        self.config = config
        self._q_base = np.diag([config.pos_q_pos_m ** 2] * 3
                                + [config.pos_q_vel_m_s ** 2] * 3
                                + [(config.pos_q_accel_bias_g * G0) ** 2] * 3)
        self._F = np.eye(9)
        self._filter = _PosVelFilter()
        self.initialized = False
        self.last_position: Optional[Innovation] = None
        self.last_velocity: Optional[Innovation] = None
        self.last_perfect: Optional[Innovation] = None
        self._H_pos = np.hstack([np.eye(3), np.zeros((3, 6))])
        self._H_vd = np.zeros((1, 9))
        self._H_vd[0, 5] = 1.0
        self._H_perfect = np.zeros((2, 9))
        self._H_perfect[0, 4] = 1.0
        self._H_perfect[1, 5] = 1.0
        self._dcm = dcm_body_to_ned(0.0, 0.0, 0.0)
        self._R_pos_key: Optional[tuple] = None  # (σ_h, σ_v) of the cached R below
        self._R_pos = np.eye(3)
        self._Q_dt: Optional[float] = None  # dt of the cached Q = Q_base·dt

    @property
    def position(self) -> tuple:
        return tuple(self._filter.x[0:3, 0].tolist())

    @property
    def velocity_body(self) -> tuple:
        return tuple(self._filter.x[3:6, 0].tolist())

    @property
    def accel_bias(self) -> tuple:
        return tuple(self._filter.x[6:9, 0].tolist())

    @property
    def P(self) -> np.ndarray:
        return self._filter.P

    def velocity_ned(self) -> tuple:
        c = self._dcm
        u, v, w = self.velocity_body
        return tuple(c[i][0] * u + c[i][1] * v + c[i][2] * w for i in range(3))

    def initialize(self, ned: Sequence[float], vel_ned: Sequence[float],
                   attitude: Sequence[float], pos_std_m: float, vel_std_m_s: float) -> None:
        c = dcm_body_to_ned(*attitude)
        self._dcm = c
        vb = [sum(c[j][i] * vel_ned[j] for j in range(3)) for i in range(3)]  # C_n^b v^n
        self._filter.x = np.array([[ned[0]], [ned[1]], [ned[2]],
                                   [vb[0]], [vb[1]], [vb[2]], [0.0], [0.0], [0.0]])
        pb = self.config.pos_p0_accel_bias_m_s2 ** 2
        self._filter.P = np.diag([pos_std_m ** 2] * 3 + [vel_std_m_s ** 2] * 3 + [pb] * 3)
        self.initialized = True

    def predict(self, specific_force: Sequence[float], attitude: Optional[Sequence[float]],
                gyro_corrected: Sequence[float], dt: float, dcm=None) -> None:
        """Time update (eq. 24) with ``f^b``, Θ and ω - b_g as control; ``dcm``: C_b^n
        of Θ when the caller has it (then ``attitude`` is not read)."""
        f = self._filter
        # Python floats carry the same IEEE doubles as numpy's scalars, op for op
        px, py, pz, u, v, w, bx, by, bz = f.x[:, 0].tolist()
        c = dcm_body_to_ned(*attitude) if dcm is None else dcm
        self._dcm = c
        p, q, r = gyro_corrected
        # ACF = ω × v^b (eq. 26)
        acf = (q * w - r * v, r * u - p * w, p * v - q * u)
        # gravity in body axes: C_n^b [0, 0, g]^T = g·(third row of C_b^n)
        c0, c1, c2 = c
        dvx = (specific_force[0] - bx) + c2[0] * G0 - acf[0]
        dvy = (specific_force[1] - by) + c2[1] * G0 - acf[1]
        dvz = (specific_force[2] - bz) + c2[2] * G0 - acf[2]
        nx = np.array((px + dt * (c0[0] * u + c0[1] * v + c0[2] * w),
                       py + dt * (c1[0] * u + c1[1] * v + c1[2] * w),
                       pz + dt * (c2[0] * u + c2[1] * v + c2[2] * w),
                       u + dt * dvx, v + dt * dvy, w + dt * dvz, bx, by, bz)).reshape(9, 1)
        # (element by element, the unit diagonal from np.eye: cheaper than the
        # nested-sequence assignments, the same products)
        F = self._F
        F[0, 3], F[0, 4], F[0, 5] = c0[0] * dt, c0[1] * dt, c0[2] * dt
        F[1, 3], F[1, 4], F[1, 5] = c1[0] * dt, c1[1] * dt, c1[2] * dt
        F[2, 3], F[2, 4], F[2, 5] = c2[0] * dt, c2[1] * dt, c2[2] * dt
        # ∂(-ω × v)/∂v = -[ω×]
        F[3, 4], F[3, 5] = r * dt, -q * dt
        F[4, 3], F[4, 5] = -r * dt, p * dt
        F[5, 3], F[5, 4] = q * dt, -p * dt
        f.F = F
        if dt != self._Q_dt:  # the pre-integration span is nearly always the same
            F[3, 6] = F[4, 7] = F[5, 8] = -dt
            f.Q = self._q_base * dt
            self._Q_dt = dt
        f.predict_to(nx)

    def update_position(self, ned: Sequence[float], std_h_m: float, std_v_m: float,
                        time_s: float = 0.0) -> Innovation:
        """GNSS position measurement (eq. 25)."""
        if self._R_pos_key != (std_h_m, std_v_m):  # the receiver's accuracies change seldom
            self._R_pos = np.diag([std_h_m ** 2, std_h_m ** 2, std_v_m ** 2])
            self._R_pos_key = (std_h_m, std_v_m)
        z = np.array([[ned[0]], [ned[1]], [ned[2]]])
        self._filter.update_linear(z, self._H_pos, slice(0, 3), self._R_pos)
        self.last_position = self._innovation(time_s)
        return self.last_position

    def update_down_velocity(self, vel_ned: Sequence[float], std_m_s: float,
                             time_s: float = 0.0) -> Innovation:
        """Body-down velocity from GNSS velocity: ``(C_n^b v^n)_z`` (eq. 25)."""
        c = self._dcm
        v_down_body = c[0][2] * vel_ned[0] + c[1][2] * vel_ned[1] + c[2][2] * vel_ned[2]
        self._filter.update_linear(np.array([[v_down_body]]), self._H_vd, slice(5, 6),
                                   np.array([[std_m_s ** 2]]))
        self.last_velocity = self._innovation(time_s)
        return self.last_velocity

    def update_perfect(self, std_m_s: float, time_s: float = 0.0,
                       target: Sequence[float] = (0.0, 0.0)) -> Innovation:
        """"Perfect measurement" v_y^b = v_z^b = target (thesis: 0) during outages."""
        z = np.array([[target[0]], [target[1]]])
        self._filter.update_linear(z, self._H_perfect, slice(4, 6), np.eye(2) * std_m_s ** 2)
        self.last_perfect = self._innovation(time_s)
        return self.last_perfect

    def _innovation(self, time_s: float) -> Innovation:
        f = self._filter
        y = f.y
        nis = float((y.T @ f.SI @ y)[0, 0])
        return Innovation(time_s, tuple(y[:, 0].tolist()), nis, y.shape[0])


def gnss_velocity_ned(gps) -> Optional[tuple]:
    """NED velocity of a fix: ``vel_ned_m_s`` or, failing that, ground speed and
    course with an unknown (None) vertical component."""
    if gps.vel_ned_m_s is not None:
        return tuple(gps.vel_ned_m_s)
    if gps.ground_speed_m_s is not None and gps.course_rad is not None:
        return (gps.ground_speed_m_s * math.cos(gps.course_rad),
                gps.ground_speed_m_s * math.sin(gps.course_rad), None)
    return None
