"""Cross-checks between redundant sources: each one a residual with its own σ.

Every check names the *sources* its residual depends on (health sensors, plus
``ekf`` / estimator names / ``imu1`` which have no health state of their own); the
isolation step (``voting.py``) uses exactly these signatures. Checks read the cache
directly (not ``frame.usable``), so a failed sensor keeps being judged and can
recover; learning (offsets, σ, wind) freezes while any source is under suspicion.

=====================  ==========================================================
check                  residual (sources)
=====================  ==========================================================
gyro~ahrs_rate         IMU gyro − the AHRS's body rates, per axis, learned offset
                       (raw vs bias-corrected gyro) (gyro, ahrs)
accel~gps              mean specific force over 1 s − C_bn·(a_gps − g), a_gps the
                       slope of GPS velocity over the same window (accel, gps, ahrs)
imu0~imu1              primary − second IMU, accel and gyro (accel|gyro, imu1_accel|
                       imu1_gyro)
airspeed~gps_wind      TAS·cosθ − |v_gps − w|, wind w learned while consistent
                       (airspeed, gps, ahrs)
baro~gps_alt           baro altitude − GPS altitude, learned datum offset (baro, gps)
baro~gps_climb         dH_baro/dt − GPS climb rate over 2 s windows (baro, gps)
mag~gps_heading        tilt-compensated magnetic heading − air-relative GPS course
                       atan2(v_E − w_E, v_N − w_N) (paper 000 §2.7), learned
                       declination offset (mag, gps, ahrs)
gps_jump               GPS position − dead reckoning from the previous fix with the
                       Doppler velocity (gps); a hard finding
gps_pos~vel            position rate over 2 s − mean Doppler velocity (gps)
ahrs~ekf, ahrs~<est>   attitude voting: AHRS vs companion EKF vs each analytical
ekf~<est>              estimator, per axis (ahrs / ekf + its inputs / estimator's
                       sensors); architectures A/B/C of paper 000 Figure 1
=====================  ==========================================================
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Deque, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from ..samples import AirDataSample, AttitudeSample, GpsSample, ImuSample, MagSample, Sample
from .geo import (G, RHO0, body_from_ned, density, local_ne, pressure_altitude_m,
                  tilt_compensated_heading, wrap_pi)
from .residuals import LearnedResidual, ResidualSpec, ResidualStatus

#: the sensors the companion EKF fuses (its attitude residuals depend on all of them)
EKF_SOURCES = ("ekf", "gyro", "accel", "mag", "gps")

#: analytical estimators -> the sensors they read (paper 000 §2.1-2.7); a fallback,
#: replaced below by what each estimator class declares
ESTIMATOR_SENSORS: Dict[str, Tuple[str, ...]] = {
    "roll_track_rate": ("gps",),              # eq. (13)
    "roll_yaw_rate": ("imu", "gyro", "gps"),  # eq. (11)-(12)
    "roll_mag_heading_rate": ("mag", "airspeed"),  # eq. (14)
    "roll_gravity": ("imu", "accel", "gyro"),
    "pitch_accel": ("imu", "accel", "airspeed"),  # eq. (6)
    "pitch_fpa_aoa": ("baro", "airspeed", "imu", "accel"),  # eq. (7)-(10)
    "pitch_gravity": ("imu", "accel", "gyro"),
    "heading_gps_wind": ("gps",),             # §2.7 (wind learned beforehand)
    "heading_mag": ("mag",),
    "heading_gps_course": ("gps",),
}


def _discover_estimator_sensors() -> Dict[str, Tuple[str, ...]]:
    """``{name: sensors}`` declared by the analytical estimators themselves (their
    public ``Estimator.sensors`` contract), over the fallback table above."""
    table = dict(ESTIMATOR_SENSORS)
    try:
        from ..estimators import frontend as _frontend  # noqa: F401  (imports every estimator)
        from ..estimators.base import Estimator
    except Exception:  # pragma: no cover - estimators package absent or broken
        return table
    stack = list(Estimator.__subclasses__())
    while stack:
        cls = stack.pop()
        stack.extend(cls.__subclasses__())
        name, sensors = getattr(cls, "name", None), getattr(cls, "sensors", None)
        if isinstance(name, str) and name in table and isinstance(sensors, tuple) and sensors:
            table[name] = tuple(sensors)
    return table


ESTIMATOR_SENSORS = _discover_estimator_sensors()
AXES = ("roll", "pitch", "yaw")
#: a check evaluated on new samples only repeats its last verdict this long
HOLD_S = 1.5


@dataclass(slots=True)
class CheckStatus:
    """One cross-check's verdict this epoch (a vector check folds its axes)."""

    name: str
    sources: Tuple[str, ...]
    available: bool
    active: bool = False
    hard: bool = False
    z: Optional[float] = None
    residual: Optional[float] = None
    sigma: Optional[float] = None
    unit: str = ""
    detail: str = ""

    def describe(self) -> str:
        if self.residual is None or self.sigma is None:
            return f"{self.name} inconsistent"
        return (f"{self.name} residual {self.residual:+.3g} {self.unit} "
                f"= {abs(self.z or 0):.1f}σ (σ {self.sigma:.3g} {self.unit})")

    def as_dict(self) -> dict:
        return {"sources": list(self.sources), "available": self.available,
                "active": self.active, "hard": self.hard, "z": _r(self.z),
                "residual": _r(self.residual), "sigma": _r(self.sigma)}


def _r(x):
    return None if x is None else round(float(x), 5)


class VectorResidual:
    """Per-axis residuals judged together: active if any axis is."""

    def __init__(self, name: str, axes: Sequence[str], spec: ResidualSpec):
        self.name = name
        self.parts = [LearnedResidual(f"{name}.{a}", spec) for a in axes]

    def update(self, t: float, values: Optional[Sequence[Optional[float]]],
               sigmas: Sequence[float] = (), learn: bool = True) -> List[ResidualStatus]:
        if values is None:
            return [part.update(t, None, 0.0, learn) for part in self.parts]
        ns = len(sigmas)
        return [part.update(t, values[i], sigmas[i] if i < ns else 0.0, learn)
                for i, part in enumerate(self.parts)]


def fold(name: str, sources: Tuple[str, ...], statuses: Iterable[ResidualStatus],
         unit: str) -> CheckStatus:
    # one pass (runs ~25 times per epoch); ``worst`` is the first of the largest |z|,
    # as max() would pick
    worst = None
    worst_key = 0.0
    ready = active = hard = False
    for s in statuses:
        if s.residual is None and not s.active:
            continue
        z = s.z
        key = abs(z) if z is not None else (1e9 if s.active else 0)
        if worst is None or key > worst_key:
            worst, worst_key = s, key
        ready = ready or s.ready
        active = active or s.active
        hard = hard or s.hard
    if worst is None:
        return CheckStatus(name, sources, False)
    return CheckStatus(name, sources, ready, active, hard, worst.z, worst.residual, worst.sigma,
                       unit, worst.name)


@dataclass(frozen=True)
class CrossCheckSpecs:
    """Residual specs per check family (units in each check's residual unit)."""

    #: raw gyro vs bias-corrected AHRS rates: the offset (gyro bias) is learned in
    #: warm-up, then only very slowly, so a bias step is not absorbed
    gyro: ResidualSpec = ResidualSpec(sigma_floor=0.01, learn_offset=True, filter_tau_s=0.6,
                                      offset_tau_s=900.0)
    accel: ResidualSpec = ResidualSpec(sigma_floor=0.8, filter_tau_s=1.0)
    imu_pair: ResidualSpec = ResidualSpec(sigma_floor=0.05, learn_offset=True)
    #: the wind triangle misses wind shear in climbs and lags the learned wind: a
    #: 0.7 m/s floor gave 7 false alarms per clean hour in the JSBSim flights
    airspeed: ResidualSpec = ResidualSpec(sigma_floor=1.0, filter_tau_s=1.0, sigma_up_tau_s=60.0)
    #: pressure altitude vs geometric altitude differ by T/T_ISA (a few % of height
    #: changes), so the datum offset is re-learned within about a minute
    baro_alt: ResidualSpec = ResidualSpec(sigma_floor=1.5, learn_offset=True, filter_tau_s=1.0,
                                          offset_tau_s=40.0)
    baro_climb: ResidualSpec = ResidualSpec(sigma_floor=0.3, filter_tau_s=0.5)
    mag: ResidualSpec = ResidualSpec(sigma_floor=math.radians(4.0), learn_offset=True,
                                     wrap_angle=True, filter_tau_s=1.0)
    gps_vel: ResidualSpec = ResidualSpec(sigma_floor=0.3, filter_tau_s=1.0)
    #: analytical estimators are quasi-static approximations (paper 000 Table 1:
    #: 1.2-3.3 deg RMS roll/pitch, ~11 deg heading); σ never below 3 deg
    #: (their σ may follow manoeuvre-dependent errors faster: sigma_up_tau_s 20 s)
    attitude: ResidualSpec = ResidualSpec(sigma_floor=math.radians(3.0), learn_offset=True,
                                          wrap_angle=True, filter_tau_s=1.0,
                                          offset_tau_s=300.0, sigma_up_tau_s=20.0)
    #: GPS jump: innovation > max(jump_k · learned σ, jump_min_m) is a hard finding
    jump_k: float = 8.0
    jump_min_m: float = 8.0
    jump_hold_s: float = 3.0
    #: wind learning time constant and the speeds below which air checks are off
    wind_tau_s: float = 20.0
    min_flight_speed_m_s: float = 6.0
    #: mag-vs-GPS heading only while nearly wings-level (sideslip and turn errors)
    mag_max_roll_rad: float = math.radians(25.0)
    #: off by default: a constant learned offset cannot follow compass deviation,
    #: which varies with heading (on the real ArduPlane log the residual reaches
    #: 78 deg in turns with no fault); a deviation model (A + B sinψ + C cosψ …)
    #: would be needed. The magnetometer is still checked through the heading_mag /
    #: roll_mag_heading_rate estimator residuals and its validators.
    mag_gps_heading: bool = False


class CrossChecks:
    """Holds the buffers and learned state of every cross-check."""

    def __init__(self, specs: CrossCheckSpecs = CrossCheckSpecs()):
        self.specs = s = specs
        self.gyro_hist: Deque[Tuple[float, Tuple[float, float, float]]] = deque(maxlen=400)
        self.accel_hist: Deque[Tuple[float, Tuple[float, float, float]]] = deque(maxlen=400)
        self.imu1: Optional[ImuSample] = None
        self.gps_hist: Deque[tuple] = deque(maxlen=60)  # (t, n, e, alt, vn, ve, vd|None)
        self.baro_hist: Deque[Tuple[float, float]] = deque(maxlen=200)
        self.tas: Optional[Tuple[float, float]] = None  # (t, m/s)
        self.mag: Optional[MagSample] = None
        self.origin: Optional[Tuple[float, float]] = None
        self.wind_ne: Optional[List[float]] = None
        self.wind_time_s = 0.0
        self._last_ahrs_t: Optional[float] = None
        self._last_gps_t: Optional[float] = None
        self._jump_until: float = -math.inf
        self._jump_size = 0.0
        self._innov_var: Optional[float] = None
        self.innovation: Optional[Tuple[float, float]] = None
        self.r_gyro = VectorResidual("gyro~ahrs_rate", ("p", "q", "r"), s.gyro)
        self.r_accel = VectorResidual("accel~gps", ("x", "y", "z"), s.accel)
        self.r_pair_acc = VectorResidual("imu0~imu1.accel", ("x", "y", "z"), s.imu_pair)
        self.r_pair_gyr = VectorResidual("imu0~imu1.gyro", ("x", "y", "z"),
                                         ResidualSpec(sigma_floor=0.01, learn_offset=True))
        self.r_air = LearnedResidual("airspeed~gps_wind", s.airspeed)
        self.r_baro = LearnedResidual("baro~gps_alt", s.baro_alt)
        self.r_climb = LearnedResidual("baro~gps_climb", s.baro_climb)
        self.r_mag = LearnedResidual("mag~gps_heading", s.mag)
        self.r_gpsvel = VectorResidual("gps_pos~vel", ("n", "e"), s.gps_vel)
        self.r_att: Dict[str, VectorResidual] = {}
        self.att_sources: Dict[str, Tuple[str, ...]] = {}
        self._merged_cache: Dict[Tuple[Tuple[str, ...], Tuple[str, ...]], Tuple[str, ...]] = {}
        self._cache_status: Dict[str, CheckStatus] = {}
        self._status_time: Dict[str, float] = {}

    # ------------------------------------------------------------------ samples
    def observe(self, sample: Sample, primary_imu: Optional[int],
                mag_instance: Optional[int] = 0) -> None:
        if isinstance(sample, ImuSample):
            if primary_imu is None or sample.instance == primary_imu:
                if _finite3(sample.gyro_rad_s):
                    self.gyro_hist.append((sample.time_s, sample.gyro_rad_s))
                if _finite3(sample.specific_force_m_s2):
                    self.accel_hist.append((sample.time_s, sample.specific_force_m_s2))
            elif sample.instance == 1 or self.imu1 is None or sample.instance == self.imu1.instance:
                self.imu1 = sample
        elif isinstance(sample, GpsSample):
            self._observe_gps(sample)
        elif isinstance(sample, AirDataSample):
            self._observe_air(sample)
        elif isinstance(sample, MagSample):
            if mag_instance is not None and sample.instance != mag_instance:
                return
            if _finite3(sample.field_gauss):
                self.mag = sample

    def _observe_gps(self, g: GpsSample) -> None:
        if g.instance != 0 or not g.has_fix or g.lat_rad is None or g.lon_rad is None:
            return
        if not (math.isfinite(g.lat_rad) and math.isfinite(g.lon_rad)):
            return
        if self.origin is None:
            self.origin = (g.lat_rad, g.lon_rad)
        n, e = local_ne(g.lat_rad, g.lon_rad, self.origin)
        vel = g.vel_ne_m_s
        vd = g.vel_ned_m_s[2] if g.vel_ned_m_s is not None else None
        alt = g.alt_msl_m
        prev = self.gps_hist[-1] if self.gps_hist else None
        if prev is not None and g.time_s <= prev[0]:
            return  # duplicate or reordered fix
        if prev is not None and vel is not None and prev[4] is not None and \
                0.0 < g.time_s - prev[0] <= 2.0:
            dt = g.time_s - prev[0]
            pn = prev[1] + 0.5 * (prev[4] + vel[0]) * dt  # dead reckoning (trapezoid)
            pe = prev[2] + 0.5 * (prev[5] + vel[1]) * dt
            innov = (n - pn, e - pe)
            size = math.hypot(*innov)
            self.innovation = innov
            sigma = math.sqrt(self._innov_var) if self._innov_var is not None else 1.0
            limit = max(self.specs.jump_k * max(sigma, 0.3), self.specs.jump_min_m)
            if size > limit:
                self._jump_until = g.time_s + self.specs.jump_hold_s
                self._jump_size = size
            else:
                v = size * size
                self._innov_var = v if self._innov_var is None else \
                    self._innov_var + 0.02 * (v - self._innov_var)
        else:
            self.innovation = None
        if prev is not None and g.time_s - prev[0] > 2.0:
            self.gps_hist.clear()
        self.gps_hist.append((g.time_s, n, e, alt, vel[0] if vel else None,
                              vel[1] if vel else None, vd))

    def _observe_air(self, a: AirDataSample) -> None:
        rho = density(_air_static(a), a.temperature_k)
        tas = None
        if a.tas_m_s is not None and math.isfinite(a.tas_m_s):
            tas = a.tas_m_s
        elif a.diff_pressure_pa is not None and math.isfinite(a.diff_pressure_pa):
            tas = math.sqrt(2.0 * max(a.diff_pressure_pa, 0.0) / rho)  # Bernoulli, q = ½ρV²
        elif a.ias_m_s is not None and math.isfinite(a.ias_m_s):
            tas = a.ias_m_s * math.sqrt(RHO0 / rho)  # EAS -> TAS
        if tas is not None:
            self.tas = (a.time_s, tas)
        h = pressure_altitude_m(a.static_pressure_pa)
        if h is None and a.static_pressure_pa is None and a.baro_alt_m is not None and \
                math.isfinite(a.baro_alt_m) and not self._has_static:
            h = a.baro_alt_m
        if a.static_pressure_pa is not None:
            self._has_static = True
        if h is not None:
            if self.baro_hist and a.time_s <= self.baro_hist[-1][0]:
                return
            self.baro_hist.append((a.time_s, h))

    _has_static = False

    # ------------------------------------------------------------------ epoch
    def evaluate(self, now: float, cache, values: Mapping[str, Optional[float]],
                 diagnostics: Mapping[str, object], suspicious: Iterable[str]) -> Dict[str, CheckStatus]:
        """All checks at epoch time ``now``. ``suspicious``: sources whose learning
        must freeze (not OK)."""
        sus = set(suspicious)
        out: Dict[str, CheckStatus] = {}
        ahrs = cache.ahrs if cache.ahrs is not None and now - cache.ahrs.time_s <= 1.0 else None
        new_ahrs = ahrs is not None and ahrs.time_s != self._last_ahrs_t
        if ahrs is not None:
            self._last_ahrs_t = ahrs.time_s
        gps_new = bool(self.gps_hist) and self.gps_hist[-1][0] != self._last_gps_t
        if self.gps_hist:
            self._last_gps_t = self.gps_hist[-1][0]

        out["gyro~ahrs_rate"] = self._gyro_vs_ahrs(now, ahrs, new_ahrs, sus)
        out["accel~gps"] = self._accel_vs_gps(now, ahrs, gps_new, sus)
        out.update(self._imu_pair(now, sus))
        out["airspeed~gps_wind"] = self._airspeed(now, ahrs, values, sus)
        out["baro~gps_alt"], out["baro~gps_climb"] = self._baro(now, gps_new, sus)
        if self.specs.mag_gps_heading:
            out["mag~gps_heading"] = self._mag(now, ahrs, sus)
        out["gps_jump"] = self._gps_jump(now)
        out["gps_pos~vel"] = self._gps_pos_vel(now, gps_new, sus)
        out.update(self._attitude(now, ahrs, values, diagnostics, sus))
        return out

    def _gyro_vs_ahrs(self, now, ahrs, new_ahrs, sus) -> CheckStatus:
        src = ("gyro", "ahrs")
        res = None
        if new_ahrs and ahrs.rates_rad_s is not None and self.gyro_hist:
            t, w = _nearest(self.gyro_hist, ahrs.time_s)
            if abs(t - ahrs.time_s) <= 0.06 and _finite3(ahrs.rates_rad_s):
                res = tuple(a - b for a, b in zip(w, ahrs.rates_rad_s))
        if res is None and not new_ahrs and ahrs is not None:
            return self._hold("gyro~ahrs_rate", src, self.r_gyro, now)
        st = self.r_gyro.update(now, res, learn=sus.isdisjoint(src))
        return self._keep(fold("gyro~ahrs_rate", src, st, "rad/s"), now)

    def _accel_vs_gps(self, now, ahrs, gps_new, sus) -> CheckStatus:
        src = ("accel", "gps", "ahrs")
        if not gps_new:
            return self._hold("accel~gps", src, self.r_accel, now)
        res = None
        hist = [h for h in self.gps_hist if h[4] is not None and self.gps_hist[-1][0] - h[0] <= 1.0]
        if ahrs is not None and len(hist) >= 3 and hist[-1][0] - hist[0][0] >= 0.6:
            t = np.array([h[0] for h in hist])
            a_n = _slope(t, [h[4] for h in hist])
            a_e = _slope(t, [h[5] for h in hist])
            f = _window(self.accel_hist, t[0], t[-1])
            # vertical acceleration: curvature of GPS altitude over 2 s (GPS_RAW_INT
            # has no vertical velocity), a_d = −d²h/dt²
            alt = [(h[0], h[3]) for h in self.gps_hist
                   if h[3] is not None and self.gps_hist[-1][0] - h[0] <= 2.0]
            a_d = 0.0
            if len(alt) >= 6:
                a_d = -2.0 * _quadratic_coefficient([x[0] for x in alt], [x[1] for x in alt])
            if len(f) >= 3:
                f_mean = np.mean(np.array(f), axis=0)
                # specific force f = C_bn (a − g), g = (0, 0, +g) in NED
                exp = body_from_ned(ahrs.roll_rad, ahrs.pitch_rad, ahrs.yaw_rad, (a_n, a_e, a_d - G))
                res = tuple(float(f_mean[i] - exp[i]) for i in range(3))
        st = self.r_accel.update(now, res, learn=sus.isdisjoint(src))
        return self._keep(fold("accel~gps", src, st, "m/s²"), now)

    def _imu_pair(self, now, sus) -> Dict[str, CheckStatus]:
        # the second IMU's two halves are separate sources: a gyro-only fault there
        # must not be exonerated by its healthy accelerometer
        a_src, g_src = ("accel", "imu1_accel"), ("gyro", "imu1_gyro")
        b = self.imu1
        ra = rg = None
        if b is not None and now - b.time_s <= 0.5 and self.accel_hist and self.gyro_hist:
            ta, fa = _nearest(self.accel_hist, b.time_s)
            tg, wg = _nearest(self.gyro_hist, b.time_s)
            if abs(ta - b.time_s) <= 0.03 and _finite3(b.specific_force_m_s2):
                ra = tuple(x - y for x, y in zip(fa, b.specific_force_m_s2))
            if abs(tg - b.time_s) <= 0.03 and _finite3(b.gyro_rad_s):
                rg = tuple(x - y for x, y in zip(wg, b.gyro_rad_s))
        if b is None:
            return {}
        sa = self.r_pair_acc.update(now, ra, learn=sus.isdisjoint(a_src))
        sg = self.r_pair_gyr.update(now, rg, learn=sus.isdisjoint(g_src))
        return {"imu0~imu1.accel": fold("imu0~imu1.accel", a_src, sa, "m/s²"),
                "imu0~imu1.gyro": fold("imu0~imu1.gyro", g_src, sg, "rad/s")}

    def _airspeed(self, now, ahrs, values, sus) -> CheckStatus:
        src = ("airspeed", "gps", "ahrs")
        s = self.specs
        g = self.gps_hist[-1] if self.gps_hist else None
        res = None
        if g is not None and now - g[0] <= 1.0 and g[4] is not None and self.tas is not None \
                and now - self.tas[0] <= 1.0 and ahrs is not None:
            tas = self.tas[1]
            vn, ve = g[4], g[5]
            if math.hypot(vn, ve) > s.min_flight_speed_m_s or tas > s.min_flight_speed_m_s:
                psi, theta = ahrs.yaw_rad, ahrs.pitch_rad
                horiz = tas * math.cos(theta)
                w_obs = (vn - horiz * math.cos(psi), ve - horiz * math.sin(psi))
                if self.wind_ne is None:
                    self.wind_ne = list(w_obs)
                    self.wind_time_s = 0.0
                wn, we = self.wind_ne
                res = horiz - math.hypot(vn - wn, ve - we)
                z_prev = self.r_air.status.z
                learn_ok = sus.isdisjoint(src) and (z_prev is None or abs(z_prev) < 2.0)
                if learn_ok:
                    dt = 0.02 if self._last_wind_t is None else min(max(now - self._last_wind_t, 0.0), 1.0)
                    k = dt / (s.wind_tau_s + dt)
                    self.wind_ne[0] += k * (w_obs[0] - wn)
                    self.wind_ne[1] += k * (w_obs[1] - we)
                    self.wind_time_s += dt
                self._last_wind_t = now
        if self.wind_time_s < s.wind_tau_s:
            res = None if res is None else res  # judged only after warm-up (residual spec)
        st = self.r_air.update(now, res, learn=sus.isdisjoint(src))
        return self._keep(fold("airspeed~gps_wind", src, [st], "m/s"), now)

    _last_wind_t: Optional[float] = None

    def wind_ready(self) -> bool:
        return self.wind_ne is not None and self.wind_time_s >= 2.0 * self.specs.wind_tau_s

    def _baro(self, now, gps_new, sus):
        src = ("baro", "gps")
        if not gps_new:
            return (self._hold("baro~gps_alt", src, [self.r_baro], now),
                    self._hold("baro~gps_climb", src, [self.r_climb], now))
        g = self.gps_hist[-1]
        ra = rc = None
        b = self.baro_hist[-1] if self.baro_hist else None
        if b is not None and g[3] is not None and abs(b[0] - g[0]) <= 0.5:
            ra = b[1] - g[3]
        bwin = [x for x in self.baro_hist if g[0] - 2.0 <= x[0] <= g[0]]
        gwin = [x for x in self.gps_hist if g[0] - 2.0 <= x[0] and x[3] is not None]
        if len(bwin) >= 4 and len(gwin) >= 4 and bwin[-1][0] - bwin[0][0] >= 1.2 and \
                gwin[-1][0] - gwin[0][0] >= 1.2:
            climb_b = _slope([x[0] for x in bwin], [x[1] for x in bwin])
            if g[6] is not None:
                climb_g = -float(np.mean([x[6] for x in gwin if x[6] is not None]))
            else:
                climb_g = _slope([x[0] for x in gwin], [x[3] for x in gwin])
            rc = climb_b - climb_g
        learn = sus.isdisjoint(src)
        sa = self.r_baro.update(now, ra, learn=learn)
        sc = self.r_climb.update(now, rc, learn=learn)
        return (self._keep(fold("baro~gps_alt", src, [sa], "m"), now),
                self._keep(fold("baro~gps_climb", src, [sc], "m/s"), now))

    def _mag(self, now, ahrs, sus) -> CheckStatus:
        src = ("mag", "gps", "ahrs")
        s = self.specs
        res = None
        g = self.gps_hist[-1] if self.gps_hist else None
        m = self.mag
        if m is not None and now - m.time_s <= 0.5 and ahrs is not None and g is not None \
                and g[4] is not None and now - g[0] <= 1.0 and self.wind_ready() \
                and abs(ahrs.roll_rad) <= s.mag_max_roll_rad:
            vn, ve = g[4] - self.wind_ne[0], g[5] - self.wind_ne[1]
            if math.hypot(vn, ve) > s.min_flight_speed_m_s:
                hdg = tilt_compensated_heading(m.field_gauss, ahrs.roll_rad, ahrs.pitch_rad)
                if hdg is not None:
                    res = wrap_pi(hdg - math.atan2(ve, vn))  # §2.7: heading from GS, track, wind
        st = self.r_mag.update(now, res, learn=sus.isdisjoint(src))
        return self._keep(fold("mag~gps_heading", src, [st], "rad"), now)

    def _gps_jump(self, now) -> CheckStatus:
        active = now <= self._jump_until
        sigma = math.sqrt(self._innov_var) if self._innov_var is not None else None
        size = self._jump_size if active else (math.hypot(*self.innovation) if self.innovation else None)
        z = None if sigma is None or size is None else size / max(sigma, 1e-6)
        return CheckStatus("gps_jump", ("gps",), self._innov_var is not None, active, active,
                           z, size, sigma, "m",
                           f"position jumped {self._jump_size:.1f} m from dead reckoning" if active else "")

    def _gps_pos_vel(self, now, gps_new, sus) -> CheckStatus:
        src = ("gps",)
        if not gps_new:
            return self._hold("gps_pos~vel", src, self.r_gpsvel, now)
        win = [h for h in self.gps_hist if h[4] is not None and self.gps_hist[-1][0] - h[0] <= 2.0]
        res = None
        if len(win) >= 4 and win[-1][0] - win[0][0] >= 1.0:
            span = win[-1][0] - win[0][0]
            t = np.array([h[0] for h in win])
            vn = np.array([h[4] for h in win])
            ve = np.array([h[5] for h in win])
            mean_vn = float(_trapezoid(vn, t) / span)
            mean_ve = float(_trapezoid(ve, t) / span)
            res = ((win[-1][1] - win[0][1]) / span - mean_vn,
                   (win[-1][2] - win[0][2]) / span - mean_ve)
        st = self.r_gpsvel.update(now, res, learn=sus.isdisjoint(src))
        return self._keep(fold("gps_pos~vel", src, st, "m/s"), now)

    # ---------------------------------------------------------- attitude voting
    def _attitude(self, now, ahrs, values, diagnostics, sus) -> Dict[str, CheckStatus]:
        """Pairwise residuals among AHRS, the companion EKF and each analytical
        estimator that produced a value this epoch (per axis)."""
        est_diag = diagnostics.get("estimators") if isinstance(diagnostics, Mapping) else None
        sources: Dict[str, Tuple[Tuple[str, ...], Dict[str, Tuple[float, float]]]] = {}
        if ahrs is not None:
            sources["ahrs"] = (("ahrs",), {"roll": (ahrs.roll_rad, 0.0), "pitch": (ahrs.pitch_rad, 0.0),
                                          "yaw": (ahrs.yaw_rad, 0.0)})
        ekf = {}
        ekf_diag = diagnostics.get("ekf") if isinstance(diagnostics, Mapping) else None
        for axis in AXES:
            v = values.get(f"ekf_{axis}")
            if v is not None and math.isfinite(v):
                ekf[axis] = (v, _ekf_sigma(ekf_diag, axis))
        if ekf:
            sources["ekf"] = (EKF_SOURCES, ekf)
        for name, sensors in ESTIMATOR_SENSORS.items():
            v = values.get(name)
            if v is None or not math.isfinite(v):
                continue
            axis = "yaw" if name.startswith("heading") else name.split("_", 1)[0]
            sig, published = _estimator_info(est_diag, name)
            sources[name] = (self._merged((name,), tuple(published or sensors)), {axis: (v, sig)})
        out: Dict[str, CheckStatus] = {}
        names = sorted(sources)
        pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]
                 if a in ("ahrs", "ekf") or b in ("ahrs", "ekf")]
        seen = set()
        for a, b in pairs:
            key = f"{a}~{b}"
            seen.add(key)
            src_a, axes_a = sources[a]
            src_b, axes_b = sources[b]
            src = self._merged(src_a, src_b)
            self.att_sources[key] = src
            vr = self.r_att.get(key)
            if vr is None:
                vr = self.r_att[key] = VectorResidual(key, AXES, self.specs.attitude)
            res, sig = [], []
            for axis in AXES:
                va, vb = axes_a.get(axis), axes_b.get(axis)
                if va is None or vb is None:
                    res.append(None)
                    sig.append(0.0)
                else:
                    res.append(wrap_pi(va[0] - vb[0]))
                    sig.append(math.hypot(va[1], vb[1]))
            st = vr.update(now, res, sig, learn=sus.isdisjoint(src))
            out[key] = fold(key, src, st, "rad")
        for key, vr in self.r_att.items():  # sources that vanished this epoch
            if key not in seen:
                st = vr.update(now, None)
                out[key] = fold(key, self.att_sources.get(key, ()), st, "rad")
        return out

    # -------------------------------------------------------------- helpers
    def _merged(self, a: Tuple[str, ...], b: Tuple[str, ...]) -> Tuple[str, ...]:
        """``a + b`` without repeats, in order; memoised (the same few source tuples
        recur every epoch)."""
        key = (a, b)
        out = self._merged_cache.get(key)
        if out is None:
            out = self._merged_cache[key] = tuple(dict.fromkeys(a + b))
        return out

    def _keep(self, status: CheckStatus, now: Optional[float] = None) -> CheckStatus:
        self._cache_status[status.name] = status
        if now is not None:
            self._status_time[status.name] = now
        return status

    def _hold(self, name, sources, residual, now: Optional[float] = None) -> CheckStatus:
        """No new input this epoch: repeat the verdict of the last evaluation while
        it is younger than ``HOLD_S`` (a silent source ends the verdict)."""
        prev = self._cache_status.get(name)
        if prev is not None and (now is None or now - self._status_time.get(name, now) <= HOLD_S):
            return prev
        return CheckStatus(name, sources, False)


def _nearest(hist, t: float):
    """Entry of a time-ordered deque of (time, value) closest to ``t`` (searched
    from the newest end, which is where ``t`` almost always is)."""
    best = None
    for item in reversed(hist):
        d = abs(item[0] - t)
        if best is None or d < best[0]:
            best = (d, item)
        elif item[0] < t:
            break
    return best[1] if best else None


def _window(hist, t0: float, t1: float):
    """Values of a time-ordered deque of (time, value) with t0 <= time <= t1."""
    out = []
    for ts, x in reversed(hist):
        if ts < t0:
            break
        if ts <= t1:
            out.append(x)
    return out


def _finite3(v) -> bool:
    return v is not None and len(v) == 3 and all(x is not None and math.isfinite(x) for x in v)


def _air_static(a: AirDataSample) -> Optional[float]:
    return a.static_pressure_pa


def _slope(t, y) -> float:
    """Least-squares slope dy/dt (closed form; np.polyfit costs ~20x more)."""
    n = len(t)
    mt = sum(t) / n
    my = sum(y) / n
    sxx = sum((a - mt) ** 2 for a in t)
    if sxx <= 0.0:
        return 0.0
    return float(sum((a - mt) * (b - my) for a, b in zip(t, y)) / sxx)


def _quadratic_coefficient(t, y) -> float:
    """Leading coefficient of the least-squares parabola through ``(t, y)``: what
    ``np.polyfit(t, y, 2)[0]`` gives (rounding aside) at a tenth of the cost. The
    coefficient does not depend on the time origin, so times are centred (then
    the normal equations lose their odd first moment)."""
    n = len(t)
    mt = sum(t) / n
    s2 = s3 = s4 = sy = sty = st2y = 0.0
    for a, b in zip(t, y):
        u = a - mt
        u2 = u * u
        s2 += u2
        s3 += u2 * u
        s4 += u2 * u2
        sy += b
        sty += u * b
        st2y += u2 * b
    # Cramer's rule on [[n, 0, s2], [0, s2, s3], [s2, s3, s4]] c = [sy, sty, st2y]
    det = n * (s2 * s4 - s3 * s3) - s2 * s2 * s2
    if det == 0.0:
        return 0.0
    return (n * (s2 * st2y - s3 * sty) - sy * s2 * s2) / det


def _ekf_sigma(diag, axis: str) -> float:
    """1-σ of the EKF attitude from its diagnostics, when it publishes one."""
    if not isinstance(diag, Mapping):
        return 0.0
    for key in (f"{axis}_sigma", f"sigma_{axis}", f"{axis}_std"):
        v = diag.get(key)
        if isinstance(v, (int, float)) and math.isfinite(v):
            return float(v)
    sig = diag.get("attitude_sigma_rad") or diag.get("attitude_sigma") or diag.get("sigma")
    if isinstance(sig, Mapping):
        v = sig.get(axis)
        if isinstance(v, (int, float)) and math.isfinite(v):
            return float(v)
    if isinstance(sig, (list, tuple)) and len(sig) == 3:
        v = sig[AXES.index(axis)]
        if isinstance(v, (int, float)) and math.isfinite(v):
            return float(v)
    return 0.0


def _estimator_info(diag, name: str):
    """(sigma, sensors) an estimator published, tolerant of the layout."""
    if not isinstance(diag, Mapping):
        return 0.0, None
    entry = diag.get(name)
    if entry is None and isinstance(diag.get("estimates"), Mapping):
        entry = diag["estimates"].get(name)
    sigma, sensors = 0.0, None
    if isinstance(entry, Mapping):
        v = entry.get("sigma_rad", entry.get("sigma"))
        if isinstance(v, (int, float)) and math.isfinite(v):
            sigma = float(v)
        s = entry.get("sensors")
        if isinstance(s, (list, tuple)):
            sensors = tuple(str(x) for x in s)
    elif isinstance(entry, (list, tuple)) and len(entry) == 2:
        v = entry[1]
        if isinstance(v, (int, float)) and math.isfinite(v):
            sigma = float(v)
    return sigma, sensors


_trapezoid = getattr(np, "trapezoid", None) or getattr(np, "trapz")
