"""Wind from the GNSS ground velocity alone (the wind triangle over turns, issue 13).

Why: eq. (18) takes the GNSS course as the heading, ψ_GNSS = atan2(V_E, V_N), but
the course is the direction of the *ground* velocity, v = V_a·[cos ψ, sin ψ] + w
(air velocity plus wind, the triangle of Kosacki & Tomczyk eq. 15, sin/cos as
corrected in :mod:`companion.estimators.wind`). It is off the heading by the crab
angle asin(w_⊥/V_a): 5-11° on the real 15-20 m/s ALFA flights (crosswind 1-3 m/s),
the largest single part of the EKF heading error there. Paper 000 §2.7 removes it
with a learned wind ("heading from GPS": ψ = atan2(v_E − U_E, v_N − U_N)); here the
wind must be learned without airspeed, magnetometer or the autopilot's heading (the
EKF stays independent of the AHRS it stands in for).

Model. With the air speed V_a and the wind w slowly varying, every ground velocity
lies on a circle of radius V_a about w:

    ‖v − w‖² = V_a²   ⇔   2 v·w + c = ‖v‖²,   c = V_a² − ‖w‖²          (1)

linear in θ = (w_N, w_E, c) — the circle fit, heading-free. One straight leg gives
one direction of v only (the cross-track wind and c are then confounded); a turn
spans the circle and fixes all three. θ is a random walk (wind and airspeed drift),
estimated by a three-state Kalman filter, one scalar update per GNSS fix. Noise: an
air-speed change δV_a moves ‖v‖² by 2·V_a·δV_a ≈ 2‖v‖·δV_a, so (1) is divided by
2‖v‖ (the row becomes [v_N, v_E, 1/2]/‖v‖, the measurement ‖v‖/2) and its noise
is ``att_wind_circle_r_m_s``, the air-speed scatter about its slow mean (gusts, speed
changes in climbs). c's random walk has density 2·V_a·``att_wind_circle_q_airspeed_m_s``.

Output. The wind is *released* (used for ψ) once the larger 1-σ axis of its
covariance is below ``att_wind_circle_release_m_s``: on a straight leg P grows along
the unobservable cross-track axis and the wind is withheld until the next turn. The
heading measurement is then ψ = atan2(v_E − w_E, v_N − w_N) (§2.7), and its error
from the wind is σ_w/‖v − w‖ (a consider term for the reported yaw σ, the EKF's A.2
10° heading noise is unchanged).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Optional, Tuple

import numpy as np

from .kalman_forms import largest_eigenvalue_2x2


class CircleWind:
    """Kalman filter on θ = (w_N, w_E, V_a² − ‖w‖²) from GNSS ground velocities, eq. (1)."""

    #: innovations beyond the gate for this long restart the fit, s
    REFIT_S = 3.0
    #: ground-speed change beyond which a fix is not on a slow circle, m/s²
    MAX_SPEED_RATE = 1.5
    #: 1-σ of the first fix's ground speed as the air speed (the prior on c), m/s
    PRIOR_AIRSPEED_M_S = 10.0

    def __init__(self, r_m_s: float = 1.0, q_wind_m_s: float = 0.05,
                 q_airspeed_m_s: float = 0.3, release_m_s: float = 0.7,
                 min_speed_m_s: float = 5.0, gate_sigma: float = 4.0) -> None:
        self.r = r_m_s * r_m_s
        self.q_wind = q_wind_m_s * q_wind_m_s
        self.q_airspeed = q_airspeed_m_s
        self.release_m_s = release_m_s
        self.min_speed_m_s = min_speed_m_s
        self.gate_sigma = gate_sigma
        self.rejected = 0
        self.refits = 0
        self._q_diag = np.zeros((3, 3))  # diag(q_wind, q_wind, q_c), refilled per fix
        self.reset()

    @classmethod
    def from_config(cls, cfg) -> "CircleWind":
        """The fit with the ``att_wind_circle_*`` settings of an :class:`EkfConfig`."""
        return cls(cfg.att_wind_circle_r_m_s, cfg.att_wind_circle_q_wind_m_s,
                   cfg.att_wind_circle_q_airspeed_m_s, cfg.att_wind_circle_release_m_s,
                   max(cfg.heading_min_speed_m_s, 5.0))

    def reset(self) -> None:
        self.x = np.zeros(3)
        # wind 10 m/s, c from an unknown air speed: effectively uninformative
        self.P = np.diag([100.0, 100.0, 1e6])
        self._sigma = None
        self.time_s: Optional[float] = None
        self._speed = 0.0
        self.updates = 0
        self._rejecting_since: Optional[float] = None
        self._speeds = deque()

    def update(self, time_s: float, vel_n: float, vel_e: float) -> None:
        """One GNSS ground velocity (m/s, north/east) at ``time_s``."""
        speed = math.hypot(vel_n, vel_e)
        if not (math.isfinite(speed) and speed >= self.min_speed_m_s):
            return
        if self.time_s is not None:
            dt = time_s - self.time_s
            if dt < -1.0:
                self.time_s = None  # the clock went back (reboot): the air has not changed
                dt = 0.0
            elif dt <= 0.0:
                return
            # c = V_a² − ‖w‖²: δc ≈ 2·V_a·δV_a, V_a taken as the last ground speed
            qc = (2.0 * max(self._speed, self.min_speed_m_s) * self.q_airspeed) ** 2
            qd = self._q_diag
            qd[0, 0] = qd[1, 1] = self.q_wind
            qd[2, 2] = qc
            self.P = self.P + qd * min(dt, 10.0)
        self.time_s = time_s
        self._speed = speed
        if self._speed_changing(time_s, speed):
            return
        if self.updates == 0:
            # prior: no wind, air speed = this ground speed ± PRIOR_AIRSPEED_M_S. With
            # c free instead, a straight leg is fitted by an unphysical circle (a
            # 15 m/s along-track wind, c < 0) that one turn cannot undo
            self.x = np.array([0.0, 0.0, speed * speed])
            self.P[2, 2] = (2.0 * speed * self.PRIOR_AIRSPEED_M_S) ** 2
            self._sigma = None
        h = np.array([vel_n / speed, vel_e / speed, 0.5 / speed])  # eq. (1) / 2‖v‖
        y = 0.5 * speed - float(h @ self.x)
        ph = self.P @ h
        s = float(h @ ph) + self.r
        if self.updates > 20 and y * y > self.gate_sigma ** 2 * s:
            # a gust or a speed change far off the slow circle; rejected for longer
            # than REFIT_S, the circle itself has moved (take-off run, a new air
            # speed): start the fit again rather than reject forever
            if self._rejecting_since is None:
                self._rejecting_since = time_s
            if time_s - self._rejecting_since < self.REFIT_S:
                self.rejected += 1
                return
            self.refits += 1
            self.reset()
            self.time_s, self._speed = time_s, speed
            y = 0.5 * speed
            ph = self.P @ h
            s = float(h @ ph) + self.r
        self._rejecting_since = None
        k = ph / s
        self.x = self.x + k * y
        self.P = self.P - k[:, None] * ph[None, :]  # np.outer's own product
        self.P = 0.5 * (self.P + self.P.T)
        self.updates += 1

    def _speed_changing(self, time_s: float, speed: float) -> bool:
        """True while the ground speed changes faster than ``MAX_SPEED_RATE`` over
        the last second: a take-off run or a dive, not a slow circle. (With V_a and
        w constant, d‖v‖/dt = w·(Ω × v_a)/‖v‖ ≤ Ω·‖w‖: 0.6 m/s² at 12°/s in 3 m/s
        of wind, so the threshold leaves turns in wind alone.)"""
        hist = self._speeds
        hist.append((time_s, speed))
        while len(hist) > 2 and time_s - hist[1][0] >= 1.0:
            hist.popleft()
        t0, v0 = hist[0]
        if time_s - t0 < 0.5:
            return True  # not known yet: wait (the first fix sets the prior below)
        return abs(speed - v0) / (time_s - t0) > self.MAX_SPEED_RATE

    @property
    def sigma_m_s(self) -> float:
        """1-σ of the wind along its worst-known axis."""
        cached = self._sigma  # asked for at every epoch; P is replaced (never edited) when it changes
        if cached is not None and cached[0] is self.P:
            return cached[1]
        sigma = math.sqrt(max(largest_eigenvalue_2x2(self.P), 0.0))
        self._sigma = (self.P, sigma)
        return sigma

    @property
    def released(self) -> bool:
        return self.updates > 0 and self.sigma_m_s <= self.release_m_s

    def wind(self) -> Optional[Tuple[float, float, float]]:
        """(w_N, w_E, σ) once released, else None."""
        if not self.released:
            return None
        return float(self.x[0]), float(self.x[1]), self.sigma_m_s

    def heading(self, vel_n: float, vel_e: float, min_air_m_s: float = 3.0
                ) -> Optional[Tuple[float, float]]:
        """(ψ, σ_ψ from the wind) of the air-relative velocity (§2.7), or None."""
        w = self.wind()
        if w is None:
            return None
        an, ae = vel_n - w[0], vel_e - w[1]
        air = math.hypot(an, ae)
        if air < min_air_m_s:
            return None
        return math.atan2(ae, an), w[2] / air
