"""Air-data and compass cross-checks: airspeed vs GPS + wind, baro vs GPS, compass vs
the GPS-wind heading (Kosacki & Tomczyk §2.7)."""

from __future__ import annotations

import math
from typing import List, Optional

import numpy as np

from .buffers import SampleBuffers
from .checkbase import CheckStatus, CrossCheck, EpochInputs, array_slope, slope
from .geo import tilt_compensated_heading, wrap_pi
from .residuals import LearnedResidual, ResidualSpec


class LearnedWind:
    """Wind (towards, NE, m/s) learned from the wind triangle while it is consistent."""

    def __init__(self, tau_s: float):
        self.tau_s = tau_s
        self.ne: Optional[List[float]] = None
        self.time_s = 0.0
        self.last_t: Optional[float] = None
        #: sensors carried over from a replaced monitor as failed by a residual, not yet
        #: back to ok: a fresh wind is not seeded from them (it would learn their fault)
        self.withheld: frozenset = frozenset()

    def ready(self) -> bool:
        return self.ne is not None and self.time_s >= 2.0 * self.tau_s


class AirspeedVsGpsWind(CrossCheck):
    """TAS·cosθ − |v_GPS − w|, the wind w learned (τ 20 s) while consistent: pitot
    blockage, icing, scale errors."""

    name, sources, unit = "airspeed~gps_wind", ("airspeed", "gps", "ahrs"), "m/s"
    #: the AHRS enters as cos θ: a pitch error δ moves the residual by TAS·sinθ·δ,
    #: 0.35 m/s for 0.2 rad at θ = 5° (a third of the 1 m/s floor), more in a climb:
    #: it may fire for the AHRS, its silence does not clear it (issue H3)
    weak_for = ("ahrs",)

    def __init__(self, buffers: SampleBuffers, spec: ResidualSpec, wind: LearnedWind,
                 min_flight_speed_m_s: float):
        super().__init__()
        self.buf = buffers
        self.wind = wind
        self.min_speed = min_flight_speed_m_s
        self.residual = LearnedResidual(self.name, spec)

    def evaluate(self, now: float, epoch: EpochInputs) -> CheckStatus:
        ahrs, sus, w = epoch.ahrs, epoch.suspicious, self.wind
        g = self.buf.latest_gps()
        tas_s = self.buf.tas
        res = None
        # the wind triangle along the heading holds for a fixed wing only
        if epoch.fixed_wing and g is not None and now - g[0] <= 1.0 and g[4] is not None \
                and tas_s is not None and now - tas_s[0] <= 1.0 and ahrs is not None:
            tas = tas_s[1]
            vn, ve = g[4], g[5]
            if math.hypot(vn, ve) > self.min_speed or tas > self.min_speed:
                psi, theta = ahrs.yaw_rad, ahrs.pitch_rad
                horiz = tas * math.cos(theta)
                w_obs = (vn - horiz * math.cos(psi), ve - horiz * math.sin(psi))
                if w.ne is None and not w.withheld.intersection(self.sources):
                    w.ne = list(w_obs)
                    w.time_s = 0.0
                if w.ne is not None:
                    wn, we = w.ne
                    res = horiz - math.hypot(vn - wn, ve - we)
                    z_prev = self.residual.status.z
                    if sus.isdisjoint(self.sources) and (z_prev is None or abs(z_prev) < 2.0):
                        dt = 0.02 if w.last_t is None else min(max(now - w.last_t, 0.0), 1.0)
                        k = dt / (w.tau_s + dt)
                        w.ne[0] += k * (w_obs[0] - wn)
                        w.ne[1] += k * (w_obs[1] - we)
                        w.time_s += dt
                    w.last_t = now
        st = self.residual.update(now, res, learn=sus.isdisjoint(self.sources))
        return self.verdict(now, [st])


class BaroVsGpsAltitude(CrossCheck):
    """ISA pressure altitude − GPS altitude, with a learned datum offset (τ 40 s)."""

    name, sources, unit = "baro~gps_alt", ("baro", "gps"), "m"

    def __init__(self, buffers: SampleBuffers, spec: ResidualSpec):
        super().__init__()
        self.buf = buffers
        self.residual = LearnedResidual(self.name, spec)

    def evaluate(self, now: float, epoch: EpochInputs) -> CheckStatus:
        if not epoch.gps_new:
            return self.hold(now)
        g = self.buf.gps_hist[-1]
        b = self.buf.baro_hist[-1] if self.buf.baro_hist else None
        res = None
        if b is not None and g[3] is not None and abs(b[0] - g[0]) <= 0.5:
            res = b[1] - g[3]
        st = self.residual.update(now, res, learn=epoch.suspicious.isdisjoint(self.sources))
        return self.verdict(now, [st])


class BaroVsGpsClimb(CrossCheck):
    """Baro climb rate − GPS climb rate, least-squares slopes over ``window_s`` (3 s).

    GPS_RAW_INT has no vertical velocity, so the GPS climb is the slope of the GPS
    altitude too (the Doppler mean where a fix has v_D). A baro drift v shows as a
    step of v in this residual while ``baro~gps_alt`` must wait for the ramp to reach
    5 × its 1.5 m floor (7.5 s at 1 m/s); judged on the 3 s slope low-passed over
    2 s with a 0.15 m/s floor (``CrossCheckSpecs.baro_climb``, docs/health.md §7.0e).
    """

    name, sources, unit = "baro~gps_climb", ("baro", "gps"), "m/s"

    def __init__(self, buffers: SampleBuffers, spec: ResidualSpec, window_s: float = 3.0):
        super().__init__()
        self.buf = buffers
        self.window_s = window_s
        #: both slopes need samples over most of the window (1.2 s of 2 s before)
        self.min_span_s = 0.6 * window_s
        self.residual = LearnedResidual(self.name, spec)

    def evaluate(self, now: float, epoch: EpochInputs) -> CheckStatus:
        if not epoch.gps_new:
            return self.hold(now)
        g = self.buf.gps_hist[-1]
        res = None
        # both histories' times rise strictly (add_air, add_gps): the windows are
        # tails, read from the newest end
        t0, t1 = g[0] - self.window_s, g[0]
        bt, bh = self.buf.baro_hist.window(t0, t1)
        gwin = []
        for x in reversed(self.buf.gps_hist):
            if x[0] < t0:
                break
            if x[3] is not None:
                gwin.append(x)
        gwin.reverse()
        span = self.min_span_s
        if len(bt) >= 4 and len(gwin) >= 4 and bt[-1] - bt[0] >= span and \
                gwin[-1][0] - gwin[0][0] >= span:
            climb_b = array_slope(bt, bh)
            if g[6] is not None:
                climb_g = -float(np.mean([x[6] for x in gwin if x[6] is not None]))
            else:
                climb_g = slope([x[0] for x in gwin], [x[3] for x in gwin])
            res = climb_b - climb_g
        st = self.residual.update(now, res, learn=epoch.suspicious.isdisjoint(self.sources))
        return self.verdict(now, [st])


class MagVsGpsHeading(CrossCheck):
    """Tilt-compensated magnetic heading − air-relative GPS course
    atan2(v_E − w_E, v_N − w_N) (Kosacki & Tomczyk §2.7), wings-level only, with a learned
    declination offset."""

    name, sources, unit = "mag~gps_heading", ("mag", "gps", "ahrs"), "rad"

    def __init__(self, buffers: SampleBuffers, spec: ResidualSpec, wind: LearnedWind,
                 min_flight_speed_m_s: float, max_roll_rad: float):
        super().__init__()
        self.buf = buffers
        self.wind = wind
        self.min_speed = min_flight_speed_m_s
        self.max_roll = max_roll_rad
        self.residual = LearnedResidual(self.name, spec)

    def evaluate(self, now: float, epoch: EpochInputs) -> CheckStatus:
        ahrs = epoch.ahrs
        res = None
        g = self.buf.latest_gps()
        m = self.buf.mag
        if m is not None and now - m.time_s <= 0.5 and ahrs is not None and g is not None \
                and g[4] is not None and now - g[0] <= 1.0 and self.wind.ready() \
                and abs(ahrs.roll_rad) <= self.max_roll:
            vn, ve = g[4] - self.wind.ne[0], g[5] - self.wind.ne[1]
            if math.hypot(vn, ve) > self.min_speed:
                hdg = tilt_compensated_heading(m.field_gauss, ahrs.roll_rad, ahrs.pitch_rad)
                if hdg is not None:
                    res = wrap_pi(hdg - math.atan2(ve, vn))  # §2.7: heading from GS, track, wind
        st = self.residual.update(now, res, learn=epoch.suspicious.isdisjoint(self.sources))
        return self.verdict(now, [st])


class MagVsEarthField(CrossCheck):
    """The compass field magnitude |B| − the learned Earth field magnitude. It is
    attitude- and heading-free: compass deviation with heading, a yaw that follows
    the compass and AHRS attitude errors do not enter, so a quiet or active
    residual speaks of the magnetometer alone. A hard-iron bias or a magnetic
    disturbance changes |B| (issue 14 item 5). The Earth field is the residual's
    learned offset: started at the first value, then with a 900 s time constant (a
    slow disturbance is not absorbed)."""

    name, sources, unit = "mag~earth_field", ("mag",), "G"

    def __init__(self, buffers: SampleBuffers, spec: ResidualSpec):
        super().__init__()
        self.buf = buffers
        self.residual = LearnedResidual(self.name, spec)
        self._last_mag_t: Optional[float] = None

    def evaluate(self, now: float, epoch: EpochInputs) -> CheckStatus:
        m = self.buf.mag
        if m is None or m.time_s == self._last_mag_t:
            return self.hold(now)
        self._last_mag_t = m.time_s
        res = None
        if now - m.time_s <= 0.5:
            res = math.sqrt(sum(v * v for v in m.field_gauss))
        st = self.residual.update(now, res, learn=epoch.suspicious.isdisjoint(self.sources))
        return self.verdict(now, [st])
