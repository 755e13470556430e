"""Heading providers: §2.7 GPS minus learned wind, GPS course, magnetometer.

§2.7 (heading from GPS): "determined using the method described in the case 2.6,
using the ground speed, the track angle and wind speed components" — i.e. eq. 15
solved for the air velocity: V_air = v_GPS − U, Ψ_E = atan2(V_air,E, V_air,N). Needs
no airspeed, magnetometer or gyro; its error is the wind error over the airspeed
(the wind itself is learned with a TAS, or without one across the AHRS heading:
:mod:`.wind`).

Companions (clearly not Kosacki & Tomczyk):
* ``heading_gps_course`` — the GPS course itself, used when no wind is known; it
  is off by the crab angle (asin(crosswind / V)).
* ``heading_mag`` — the tilt-compensated magnetometer heading (with the frontend's
  roll/pitch) plus the declination: from the in-flight compass calibration
  (:mod:`.mag_calibration`) once it is ready, before that an offset learned against
  the AHRS heading while it is trusted (circular mean), frozen otherwise. No
  estimate until one of them exists.
"""

from __future__ import annotations

import math

from ..channels import Channel
from ..physics import tilt_compensated_heading, wrap_2pi, wrap_pi
from .base import Estimator, rss
from ..sideslip import heading_slope_per_roll, zero_sideslip_heading
from .signals import euler_rates


class HeadingGpsWind(Estimator):
    """Heading from the GPS ground velocity minus the learned wind (Kosacki & Tomczyk §2.7)."""

    name = "heading_gps_wind"
    channel = Channel("heading_gps_wind", "rad_2pi",
                      "heading from GPS ground velocity minus learned wind (Kosacki & Tomczyk §2.7)",
                      "yaw", "e_h_gpsw")
    sensors = ("gps",)
    signals = ("gps velocity N/E", "learned wind")
    wind_sigma = 1.0  # set by the frontend from the learner

    def compute(self, x):
        c = self.config
        if x.gps_vel_ne is None:
            return self.missing("no GPS velocity")
        if x.wind_ne is None:
            return self.missing("wind not learned")
        an = x.gps_vel_ne[0] - x.wind_ne[0]
        ae = x.gps_vel_ne[1] - x.wind_ne[1]
        va = math.hypot(an, ae)
        if va < c.min_tas_m_s:
            return self.missing("air speed (GPS - wind) below minimum")
        psi, level = air_velocity_heading(x, an, ae, c)
        return (wrap_2pi(psi + heading_change_since_fix(x)),
                rss(self.wind_sigma / va, 0.03, level, c.model_sigma_rad))


def air_velocity_heading(x, air_n: float, air_e: float, c):
    """(heading, σ of its levelling) from the horizontal air velocity: the zero-sideslip
    form with the frontend's roll/pitch (``heading_zero_sideslip``, companion/sideslip.py), the
    vertical air velocity the GNSS one (no vertical wind); else atan2 and 0."""
    if not c.heading_zero_sideslip:
        return math.atan2(air_e, air_n), 0.0
    air_d = x.gps_vel_d if x.gps_vel_d is not None else 0.0
    return (zero_sideslip_heading(air_n, air_e, air_d, x.roll, x.pitch),
            heading_slope_per_roll(x.roll, x.pitch) * x.level_sigma)


def heading_change_since_fix(x, age_s: float = None) -> float:
    """ψ̇·age: how far the heading turned since the held GPS fix (rad), ψ̇ from the
    gyro by Kosacki & Tomczyk eq. (1); 0 without gyro or roll/pitch. ``age_s``:
    another held sample's age (the compass's), default the GPS fix's.

    The GPS velocity is held between fixes (up to 1/f_GPS old, plus gaps), so a
    heading built from it is the heading *at the fix*: in a 20 °/s turn 0.2 s old
    means 4° behind the EKF's heading at the epoch it is blended with (issue 13)."""
    age = x.gps_age_s if age_s is None else age_s
    if x.gyro is None or x.roll is None or x.pitch is None or age <= 0.0:
        return 0.0
    return euler_rates(x.roll, x.pitch, *x.gyro)[2] * age


class HeadingGpsCourse(Estimator):
    """Heading taken as the GPS course while no wind is known (off by the crab angle)."""

    name = "heading_gps_course"
    channel = Channel("heading_gps_course", "rad_2pi",
                      "heading := GPS course, wind unknown; off by the crab angle (companion, not Kosacki & Tomczyk)",
                      "yaw", "e_h_cog")
    sensors = ("gps",)
    signals = ("gps course", "gps ground speed")
    typical_wind_m_s = 3.0

    def compute(self, x):
        if x.gps_course is None or x.gps_speed is None:
            return self.missing("no GPS course")
        if x.gps_speed < self.config.min_groundspeed_m_s:
            return self.missing("ground speed below minimum")
        psi, level = air_velocity_heading(x, x.gps_speed * math.cos(x.gps_course),
                                          x.gps_speed * math.sin(x.gps_course), self.config)
        return (wrap_2pi(psi + heading_change_since_fix(x)),
                rss(math.atan(self.typical_wind_m_s / x.gps_speed), level))


class HeadingMag(Estimator):
    """Tilt-compensated magnetometer heading plus the calibrated or learned declination."""

    name = "heading_mag"
    channel = Channel("heading_mag", "rad_2pi",
                      "tilt-compensated magnetometer heading + learned declination (companion, not Kosacki & Tomczyk)",
                      "yaw", "e_h_mag")
    sensors = ("mag",)
    signals = ("mag field", "roll/pitch (frontend)", "ahrs heading (offset learning)")

    def __init__(self, config):
        super().__init__(config)
        self._s = 0.0
        self._c = 0.0
        self.learn_time_s = 0.0
        self._last_t = None

    @property
    def offset_rad(self):
        if self.learn_time_s <= 0.0:
            return None
        return math.atan2(self._s, self._c)

    def compute(self, x):
        c = self.config
        dt = 0.0 if self._last_t is None else min(max(x.now - self._last_t, 0.0), 0.2)
        self._last_t = x.now
        if x.mag_field is None:
            return self.missing("no magnetometer")
        if x.roll is None or x.pitch is None:
            return self.missing("no roll/pitch for tilt compensation")
        psi_m = tilt_compensated_heading(x.mag_field, x.roll, x.pitch)
        if psi_m is None:
            return self.missing("degenerate magnetic field")
        if c.mag_learn_declination and x.ahrs_heading is not None and dt > 0.0:
            d = wrap_pi(x.ahrs_heading - psi_m)
            a = 1.0 - math.exp(-dt / c.mag_declination_tau_s) if self.learn_time_s > 0 else 1.0
            self._s += a * (math.sin(d) - self._s)
            self._c += a * (math.cos(d) - self._c)
            self.learn_time_s += dt
        # the compass sample is held between updates (2.5 Hz with the IMU on the
        # alfa-like logs): carried to the epoch like the GPS headings
        carry = heading_change_since_fix(x, x.mag_age_s)
        # a levelling error dΦ moves a tilt-compensated heading by up to tan(I)·dΦ
        # (I the inclination), dΦ the σ of the roll that levelled it (the AHRS's, else
        # the virtual roll's)
        level = x.tan_inclination * x.level_sigma
        if x.mag_declination is not None:
            # calibrated compass: the learned Earth field's azimuth is the declination;
            # the calibration's residual says how well the compass fits its model
            sigma = x.mag_heading_sigma if x.mag_heading_sigma is not None else 0.05
            return wrap_2pi(psi_m + x.mag_declination + carry), rss(sigma, level, c.model_sigma_rad)
        if x.mag_calibrating:
            return self.missing("compass calibration still learning")
        off = self.offset_rad
        if off is None:
            return self.missing("declination not learned yet")
        # spread of the learned offset (1 − R ≈ σ²/2 for a wrapped normal)
        resultant = min(1.0, math.hypot(self._s, self._c))
        spread = math.sqrt(max(2.0 * (1.0 - resultant), 0.0))
        return wrap_2pi(psi_m + off + carry), rss(spread, 0.03, level, c.model_sigma_rad)
