"""§2.6 — track angle and ground speed from TAS, heading and the learned wind (eq. 15).

Wind is learned while GPS, airspeed and a trusted (AHRS) heading are all good:
U = v_GPS − V_h·(cosΨ, sinΨ), averaged with a first-order filter (time constant
``wind_tau_s``); it is frozen otherwise (paper: "calculated before malfunctions").
V_h is the horizontal TAS, √(V_T² − (dH/dt)²) when the baro climb rate is known.
Without a TAS (logs with no air data, issue 13) the wind is learned across the
heading instead (:class:`CrossTrackWind`, ``wind_without_airspeed``), which needs a
turn but no airspeed. Once frozen its σ grows as a random walk (``wind_drift_m_s``).

Eq. 15 as printed reads GS_E = V_T cosΨ + U_E and GS_N = V_T sinΨ + U_N. With Ψ
measured clockwise from north (Figure 2, 0–360° headings) the north component of the
air velocity is V cosΨ and the east one V sinΨ, so sin and cos are swapped in
print. The correct form, used and tested here (heading 90° ⇒ flying east):

    GS_N = V_T cosΨ + U_N,   GS_E = V_T sinΨ + U_E,   KD_E = atan2(GS_E, GS_N)

(atan2 rather than arctan(GS_E/GS_N) gives the quadrant; the result is normalised
to [0, 2π) as §2.6 asks). Heading comes from a provider that does not use GPS
(AHRS, else the magnetometer), so these are independent of the GPS they replace.
"""

from __future__ import annotations

import math
from typing import Optional

from ..channels import Channel
from ..physics import wrap_2pi
from .base import Estimator, rss
from ..sideslip import body_y_axis_ned


class CrossTrackWind:
    """Wind from GPS velocity and a trusted heading *without* airspeed (issue 13).

    Eq. 15 (corrected) across the heading: with n = (−sinΨ, cosΨ) the air velocity
    V·(cosΨ, sinΨ) drops out, n·v_GPS = n·U, one linear equation in U per epoch
    whatever the airspeed. Exponentially weighted least squares (time constant
    ``wind_tau_s``, weights ∝ dt so the result does not depend on the epoch rate);
    both components are solvable once the headings in memory spread (the normal
    matrix's smaller eigenvalue ≥ ``MIN_SPREAD`` of its trace: ≈ a 70° arc), i.e.
    after a turn. σ: residual scatter over the smaller eigenvalue, with one
    independent residual per second assumed.

    With the AHRS roll/pitch (``heading_zero_sideslip``) n is the body y axis in NED
    (companion/sideslip.py): the air velocity lies in the body x–z plane, not along the heading,
    and in a bank the two differ by ≈ α·sinΦ, a V·α·sinΦ (3–5 m/s in a loiter) bias
    of the along-n wind otherwise. With a vertical wind taken as zero,
    n_N·U_N + n_E·U_E = n·v_GPS (v_D from the GNSS, 0 if unknown)."""

    MIN_SPREAD = 0.1

    def __init__(self, tau_s: float):
        self.tau_s = tau_s
        self.A = [[0.0, 0.0], [0.0, 0.0]]
        self.b = [0.0, 0.0]
        self.var = 1.0  # m²/s², residual scatter
        self.wind_ne = None
        self.sigma_m_s = None

    def update(self, dt: float, heading: float, vel_ne, roll: Optional[float] = None,
               pitch: Optional[float] = None, vel_d: Optional[float] = None) -> None:
        lam = math.exp(-dt / self.tau_s)
        if roll is None or pitch is None:
            nx, ny, nz = -math.sin(heading), math.cos(heading), 0.0
        else:
            nx, ny, nz = body_y_axis_ned(roll, pitch, heading)
        z = nx * vel_ne[0] + ny * vel_ne[1] + (nz * vel_d if vel_d is not None else 0.0)
        A, b = self.A, self.b
        for i, ni in enumerate((nx, ny)):
            b[i] = lam * b[i] + ni * z * dt
            for j, nj in enumerate((nx, ny)):
                A[i][j] = lam * A[i][j] + ni * nj * dt
        if self.wind_ne is not None:
            r = z - (nx * self.wind_ne[0] + ny * self.wind_ne[1])
            k = min(1.0, dt / self.tau_s)
            self.var += k * (r * r - self.var)
        tr = A[0][0] + A[1][1]
        det = A[0][0] * A[1][1] - A[0][1] * A[1][0]
        disc = math.sqrt(max(0.25 * tr * tr - det, 0.0))
        min_eig = 0.5 * tr - disc
        if tr <= 0.0 or min_eig < self.MIN_SPREAD * tr:
            return  # one direction of flight: the along-heading wind is unknown
        self.wind_ne = ((A[1][1] * b[0] - A[0][1] * b[1]) / det,
                        (A[0][0] * b[1] - A[1][0] * b[0]) / det)
        self.sigma_m_s = math.sqrt(self.var / min_eig)


class WindLearner:
    """Wind (N, E) in m/s learned against GPS, with a scatter estimate."""

    def __init__(self, config):
        self.config = config
        self.wind_ne = None
        self.learn_time_s = 0.0
        self.var = 4.0  # m²/s², scatter of the instantaneous wind about the mean
        self._last_t = None
        self._cross = CrossTrackWind(config.wind_tau_s)
        self._cross_sigma = None
        #: when the wind was last learned (it is frozen since), s
        self.learned_at_s = None

    def update(self, x) -> None:
        c = self.config
        dt = 0.0 if self._last_t is None else min(max(x.now - self._last_t, 0.0), 0.2)
        self._last_t = x.now
        if (x.tas is None and c.wind_without_airspeed and x.gps_vel_ne is not None
                and x.ahrs_heading is not None and dt > 0.0
                and math.hypot(*x.gps_vel_ne) >= c.min_groundspeed_m_s):
            if c.heading_zero_sideslip:
                self._cross.update(dt, x.ahrs_heading, x.gps_vel_ne, x.ahrs_roll, x.ahrs_pitch, x.gps_vel_d)
            else:
                self._cross.update(dt, x.ahrs_heading, x.gps_vel_ne)
            if self._cross.wind_ne is not None:
                self.wind_ne, self._cross_sigma = self._cross.wind_ne, self._cross.sigma_m_s
                self.learn_time_s += dt
                self.learned_at_s = x.now
            return
        if (x.gps_vel_ne is None or x.tas is None or x.ahrs_heading is None
                or x.tas < c.min_tas_m_s or dt <= 0.0):
            return  # frozen
        self._cross_sigma = None  # a TAS again: the along-track scatter is the σ
        v_h = x.tas
        if x.climb_rate is not None and abs(x.climb_rate[0]) < x.tas:
            v_h = math.sqrt(x.tas * x.tas - x.climb_rate[0] ** 2)
        un = x.gps_vel_ne[0] - v_h * math.cos(x.ahrs_heading)
        ue = x.gps_vel_ne[1] - v_h * math.sin(x.ahrs_heading)
        if self.wind_ne is None:
            self.wind_ne = (un, ue)
        else:
            a = 1.0 - math.exp(-dt / c.wind_tau_s)
            wn, we = self.wind_ne
            dn, de = un - wn, ue - we
            self.wind_ne = (wn + a * dn, we + a * de)
            b = min(1.0, dt / 10.0)
            self.var += b * (0.5 * (dn * dn + de * de) - self.var)
        self.learn_time_s += dt
        self.learned_at_s = x.now

    @property
    def ready(self) -> bool:
        return self.wind_ne is not None and self.learn_time_s >= self.config.wind_min_learn_s

    @property
    def sigma_m_s(self) -> float:
        """Uncertainty of the mean wind: scatter over the filter's memory, floored."""
        if self._cross_sigma is not None:
            return max(0.3, self._cross_sigma)
        return max(0.3, math.sqrt(self.var) * 0.5)

    def sigma_at(self, now: float) -> float:
        """:attr:`sigma_m_s` grown for the time the wind has been frozen: a random
        walk of ``wind_drift_m_s`` per √s (the air keeps moving after the AHRS or
        the airspeed that taught it is gone)."""
        age = 0.0 if self.learned_at_s is None else max(now - self.learned_at_s, 0.0)
        return math.hypot(self.sigma_m_s, self.config.wind_drift_m_s * math.sqrt(age))


def _ground_velocity(x):
    """Eq. 15 (corrected sin/cos): ground velocity N, E from TAS, heading, wind."""
    psi = x.heading_no_gps
    un, ue = x.wind_ne
    return x.tas * math.cos(psi) + un, x.tas * math.sin(psi) + ue


def _eq15_inputs_missing(x, c):
    """Why eq. (15) cannot run now (TAS, a GPS-free heading, a learned wind), or None."""
    if x.tas is None or x.tas < c.min_tas_m_s:
        return "no TAS above minimum"
    if x.heading_no_gps is None:
        return "no heading independent of GPS"
    if x.wind_ne is None:
        return "wind not learned"
    return None


class TrackWind(Estimator):
    """Track over ground from TAS, heading and the learned wind (Kosacki & Tomczyk §2.6, eq. 15)."""

    name = "track_wind"
    channel = Channel("track_wind", "rad_2pi",
                      "track from TAS, heading and learned wind (Kosacki & Tomczyk §2.6, eq. 15, sin/cos corrected)",
                      None, "e_trk_w")
    sensors = ("airspeed",)
    signals = ("tas", "heading (AHRS or magnetometer)", "learned wind")
    wind_sigma = 1.0  # set by the frontend from the learner

    def compute(self, x):
        c = self.config
        why = _eq15_inputs_missing(x, c)
        if why:
            return self.missing(why)
        gn, ge = _ground_velocity(x)
        gs = math.hypot(gn, ge)
        if gs < c.min_groundspeed_m_s:
            return self.missing("estimated ground speed below minimum")
        # a heading error turns the air-velocity part of the ground velocity
        heading_part = x.heading_no_gps_sigma * x.tas / gs
        return (wrap_2pi(math.atan2(ge, gn)),
                rss(self.wind_sigma / gs, heading_part, 0.03, c.model_sigma_rad))


class GroundspeedWind(Estimator):
    """Ground speed from TAS, heading and the learned wind (Kosacki & Tomczyk §2.6, eq. 15)."""

    name = "groundspeed_wind"
    channel = Channel("groundspeed_wind", "m_s",
                      "ground speed from TAS, heading and learned wind (Kosacki & Tomczyk §2.6, eq. 15)",
                      None, "e_gs_w")
    sensors = ("airspeed",)
    signals = ("tas", "heading (AHRS or magnetometer)", "learned wind")
    wind_sigma = 1.0

    def compute(self, x):
        c = self.config
        why = _eq15_inputs_missing(x, c)
        if why:
            return self.missing(why)
        gn, ge = _ground_velocity(x)
        return math.hypot(gn, ge), rss(self.wind_sigma, 0.03 * x.tas,
                                       x.heading_no_gps_sigma * self.wind_sigma)
