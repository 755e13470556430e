"""Pipeline component: the independent AHRS (dual-structure EKF, thesis ch. 5 + 8).

``observe``: every primary :class:`ImuSample` drives one prediction (dt from the
sample times, clamped; a long gap or time going back resets the filters); every
:class:`GpsSample` queues a heading (eq. 18-19) and, once validated (eq. 27-28),
updates the position/velocity EKF. ``epoch`` writes the channels and
``frame.diagnostics["ekf"]`` (innovations, NIS, counters) for the health monitor.

Accelerometer source: ``cache.filtered_imu`` (the adaptive pre-filter's output, late
by its ``accel_delay_s``) when present, else the raw IMU with zero delay. The gyro is
always the raw, current rate; the delayed estimator delays it itself (ch. 8).
Health verdicts (``frame.usable``) are read at each epoch and applied to the next
samples: a failed accelerometer stops accelerometer aiding, a failed GNSS stops
heading/position aiding (the position EKF then coasts on perfect measurements), a
failed gyro makes the attitude unavailable (it is re-initialised on recovery).
The magnetometer is not used by this estimator (the thesis's AHRS has none).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from math import isfinite
from typing import Dict, Optional

from ..channels import Channel
from ..core import Component, EpochFrame, SensorCache
from ..samples import NAV_SOLUTION_INSTANCE, AttitudeSample, GpsSample, ImuSample, Sample
from .config import EkfConfig
from .delayed import DelayedAttitudeEstimator
from .geodesy import LocalTangentPlane
from .fix_lateness import FixLateness
from .gnss_track import GnssTrackHistory
from .gnss_validation import GnssValidator
from .output_age import OutputAgeLimit
from .position import PositionEkf, gnss_velocity_ned
from .gnss_gravity import quat_rotate_inverse
from .rotations import TWO_PI, dcm_body_to_ned, dcm_from_quat
from .wind_circle import CircleWind

EKF_CHANNELS = (
    Channel("ekf_roll", "rad", "independent AHRS (dual-structure EKF) roll", "roll", "ekf_roll"),
    Channel("ekf_pitch", "rad", "independent AHRS (dual-structure EKF) pitch", "pitch", "ekf_pitch"),
    Channel("ekf_yaw", "rad_2pi", "independent AHRS heading from GNSS-aided EKF, 0-360", "yaw", "ekf_yaw"),
    Channel("ekf_accel_aiding", "1", "1 when the dynamics detector let the accelerometer aid (eq. 20-22)",
            None, "ekf_aacc"),
    Channel("ekf_gyro_bias_x", "rad_s", "estimated gyro bias, body x", None, "ekf_bgx"),
    Channel("ekf_gyro_bias_y", "rad_s", "estimated gyro bias, body y", None, "ekf_bgy"),
    Channel("ekf_gyro_bias_z", "rad_s", "estimated gyro bias, body z", None, "ekf_bgz"),
    Channel("ekf_accel_delay", "s", "accelerometer delay compensated by the delayed estimator",
            None, "ekf_adly"),
    Channel("ekf_pos_n", "m", "EKF position north of the first GNSS fix", None, "ekf_pn"),
    Channel("ekf_pos_e", "m", "EKF position east of the first GNSS fix", None, "ekf_pe"),
    Channel("ekf_pos_d", "m", "EKF position down from the first GNSS fix", None, "ekf_pd"),
    Channel("ekf_vel_n", "m_s", "EKF velocity north", None, "ekf_vn"),
    Channel("ekf_vel_e", "m_s", "EKF velocity east", None, "ekf_ve"),
    Channel("ekf_vel_d", "m_s", "EKF velocity down", None, "ekf_vd"),
    Channel("ekf_gnss_outage", "1", "1 while no GNSS fix has been accepted for gnss_timeout_s",
            None, "ekf_gout"),
)


log = logging.getLogger(__name__)

#: the pre-filter's output belongs to this IMU sample when within this of its time, s
FILTERED_MATCH_S = 0.1


def _finite(values) -> bool:
    try:
        return all(math.isfinite(v) for v in values)
    except TypeError:
        return False


def _finite3(v, *more) -> bool:
    """Three finite numbers in ``v`` (and in each of ``more``), checked as one sum: a NaN
    or an infinity in any makes it non-finite (a sum overflowing past 1e308, from values
    no sensor gives, is rejected as bad too)."""
    try:
        x, y, z = v
        total = x + y + z
        for w in more:
            x, y, z = w
            total += x + y + z
        return isfinite(total)
    except (TypeError, ValueError):
        return False


class EkfComponent(Component):
    """Core component: the independent dual-structure EKF (attitude + position) on filtered IMU + GNSS."""
    name = "ekf"
    channels = EKF_CHANNELS

    def __init__(self, config: EkfConfig = EkfConfig()) -> None:
        self.config = config
        self.attitude = DelayedAttitudeEstimator(config)
        self.position = PositionEkf(config)
        self.validator = GnssValidator(config)
        self.output_age = OutputAgeLimit.from_config(config)  # follows the IMU interval
        self._ltp: Optional[LocalTangentPlane] = None
        self._usable: Dict[str, bool] = {"accel": True, "gyro": True, "gps": True,
                                         "airspeed": True}
        self._last_imu_s: Optional[float] = None
        self._last_gnss_s: Optional[float] = None
        self._last_perfect_s: Optional[float] = None
        self._pos_acc = [0.0] * 6
        self._pos_dt = 0.0
        self._last_gnss_vel = None
        self._held_vyz = (0.0, 0.0)
        self._track = GnssTrackHistory(config.gnss_timeout_s, config.heading_min_speed_m_s)
        #: wind from the ground velocity alone (att_wind_circle); σψ of its heading
        self.circle_wind = CircleWind.from_config(config)
        #: the receiver fixes' lateness: against GLOBAL_POSITION_INT, else the AHRS
        self.fix_lag = FixLateness(config)
        self._yaw_wind_sigma: Optional[float] = None
        self.counters = {"imu": 0, "resets": 0, "bad_samples": 0, "gnss_accepted": 0,
                         "gnss_rejected": 0, "perfect_updates": 0, "gyro_unusable": 0,
                         "out_of_order": 0, "long_gap_reinit": 0, "gnss_late": 0,
                         "gnss_arrival_timed": 0}
        self.last_reinit: Optional[dict] = None

    # ------------------------------------------------------------------ core
    def observe(self, sample: Sample, cache: SensorCache) -> None:
        if not self.config.enabled:
            return
        if isinstance(sample, ImuSample):
            primary = cache.primary_imu_instance
            if primary is None or sample.instance == primary:
                self._on_imu(sample, cache)
        elif isinstance(sample, GpsSample):
            if sample.instance == 0:
                self._on_gps(sample, cache)
            elif sample.instance == NAV_SOLUTION_INSTANCE:
                self.fix_lag.add_nav(sample)  # the autopilot's navigation velocity: timing only
        elif isinstance(sample, AttitudeSample):
            self.fix_lag.add_attitude(sample)

    def epoch(self, frame: EpochFrame) -> None:
        for sensor in self._usable:
            self._usable[sensor] = frame.usable(sensor)
        self.fix_lag.set_ahrs_usable(frame.usable("ahrs"))
        if not self.config.enabled:
            return
        att = self.attitude
        fresh = (att.time_s is not None and att.initialized
                 and frame.time_s - att.time_s <= self.output_age.limit_s)
        values = frame.values
        outage = self._gnss_outage(att.time_s)
        if fresh:
            self._write_attitude(values, att, frame.time_s)
            values["ekf_accel_aiding"] = 1.0 if att.accel_aiding else 0.0
            bx, by, bz = att.bias
            values["ekf_gyro_bias_x"] = bx
            values["ekf_gyro_bias_y"] = by
            values["ekf_gyro_bias_z"] = bz
            values["ekf_accel_delay"] = att.delay_s
            if self.position.initialized:
                pn, pe, pd = self.position.position
                vn, ve, vd = self.position.velocity_ned()
                values.update(ekf_pos_n=pn, ekf_pos_e=pe, ekf_pos_d=pd,
                              ekf_vel_n=vn, ekf_vel_e=ve, ekf_vel_d=vd)
            values["ekf_gnss_outage"] = 1.0 if outage else 0.0
        frame.diagnostics["ekf"] = self.diagnostics(outage, frame.time_s if fresh else None)

    def fast_epoch(self, frame: EpochFrame) -> None:
        """Fast path (core two rates): only the attitude, run at every IMU epoch
        between slow epochs; the filter itself already ran in ``observe``."""
        att = self.attitude
        if (self.config.enabled and att.time_s is not None and att.initialized
                and frame.time_s - att.time_s <= self.output_age.limit_s):
            self._write_attitude(frame.values, att, frame.time_s)

    def _write_attitude(self, values, att, epoch_s: float) -> None:
        # carried to the epoch from the last IMU sample (delayed.attitude_at)
        roll, pitch, yaw = att.attitude_at(epoch_s) if self.config.output_at_epoch else att.attitude()
        values["ekf_roll"] = roll
        values["ekf_pitch"] = pitch
        values["ekf_yaw"] = (yaw % TWO_PI) if att.ekf.heading_initialized else None

    def diagnostics(self, outage: bool = False, epoch_s: Optional[float] = None) -> dict:
        att = self.attitude
        innovations = {name: inn.as_dict() for name, inn in att.last_innovations()}
        pos = self.position
        for name, inn in (("gnss_pos", pos.last_position), ("gnss_vel_down", pos.last_velocity),
                          ("perfect", pos.last_perfect)):
            if inn is not None:
                innovations[name] = inn.as_dict()
        sigma = None
        if att.initialized:
            var = [max(v, 0.0) for v in att.ekf.P.diagonal()[:3].tolist()]
            if epoch_s is not None and self.config.output_at_epoch:
                extra = att.extrapolation_variance(epoch_s)  # (the same for the three axes)
                var = [v + extra for v in var]
            if att.ekf.i_crab is not None:
                pass  # the heading's bias (crab, or the circle wind's error) is state c: in P
            elif self._yaw_wind_sigma is not None:  # ψ from the air-relative velocity
                var[2] += (self._yaw_wind_sigma ** 2
                           + math.radians(self.config.att_yaw_air_consider_sigma_deg) ** 2)
            elif not self.config.att_wind_states:  # crab bias of eq. (18), see config
                var[2] += math.radians(self.config.att_yaw_consider_sigma_deg) ** 2
            sigma = tuple(math.sqrt(v) for v in var)
        counters = dict(self.counters)
        counters.update(accel_updates=att.accel_updates, heading_updates=att.heading_updates,
                        late_headings=att.late_headings,
                        stale_accel=att.stale_accel, gravity_updates=att.gravity_updates,
                        gravity_rejected=att.gravity_rejected, accel_rejected=att.accel_rejected)
        return {
            "time_s": att.time_s,
            "delayed_time_s": att.delayed_time_s,
            "accel_delay_s": att.delay_s,
            "accel_aiding": att.accel_aiding,
            "dynamics_reason": att.detector.reason,
            "heading_initialized": att.ekf.heading_initialized,
            "init_source": att.init_source,
            "attitude_sigma_rad": sigma,
            "gnss_outage": outage,
            "gnss_deviation_m": self.validator.last_deviation_m,
            "innovations": innovations,
            "counters": counters,
            "last_reinit": self.last_reinit,
            "circle_wind": self.circle_wind.wind(),
            "yaw_from_air_velocity": self._yaw_wind_sigma is not None,
            "gnss_fix_lag_s": self.fix_lag.lag_s,
            "gnss_ahrs_lag": self.fix_lag.ahrs_diagnostics(),
        }

    # ------------------------------------------------------------------- IMU
    def _reinit(self, t: float, dt: float) -> None:
        """Re-initialise after a gap longer than ``max_dt_s`` (or a backstep), said
        in the output: counted and kept as ``last_reinit`` in the diagnostics."""
        was = self.attitude.initialized
        self._reset()
        if dt > 0.0:
            self.counters["long_gap_reinit"] += 1
        self.last_reinit = {"time_s": t, "gap_s": dt, "was_initialized": was,
                            "reason": (f"IMU gap {dt:.2f} s > max_dt_s {self.config.max_dt_s:g} s"
                                       if dt > 0.0 else f"clock went back {-dt:.2f} s")}
        if dt > 0.0 and self.counters["long_gap_reinit"] == 1:
            log.warning("ekf re-initialised at t=%.2f s: %s (further ones counted as "
                        "long_gap_reinit)", t, self.last_reinit["reason"])

    def _reset(self) -> None:
        self.attitude.reset()
        self.position.initialized = False
        self.validator.reset()
        self._last_gnss_s = None
        self._last_perfect_s = None
        self._pos_acc = [0.0] * 6
        self._pos_dt = 0.0
        self.counters["resets"] += 1

    def _on_imu(self, sample: ImuSample, cache: SensorCache) -> None:
        gyro = sample.gyro_rad_s
        raw_accel = sample.specific_force_m_s2
        t = sample.time_s
        if not (_finite3(gyro, raw_accel) and isfinite(t)):
            self.counters["bad_samples"] += 1
            return
        self.counters["imu"] += 1
        last = self._last_imu_s
        if last is None:
            dt = 0.0
        else:
            dt = t - last
            if dt > self.config.max_dt_s or dt < -self.config.reset_gap_s:
                # a gap too long to integrate, or the clock went back (reboot)
                self._reinit(t, dt)
                dt = 0.0
            elif dt <= 0.0:
                self.counters["out_of_order"] += 1  # duplicate or slightly late: skip
                return
        self._last_imu_s = t
        self.output_age.on_imu(t)
        self.fix_lag.add_imu(t, raw_accel)
        if not self._usable["gyro"]:
            if self.attitude.initialized:
                self._reset()
            self.counters["gyro_unusable"] += 1
            return
        accel, delay = raw_accel, 0.0
        filtered = cache.filtered_imu
        if filtered is not None and abs(filtered.time_s - t) <= FILTERED_MATCH_S:
            if _finite3(filtered.specific_force_m_s2) and isfinite(filtered.accel_delay_s):
                accel, delay = filtered.specific_force_m_s2, filtered.accel_delay_s
        was_init = self.attitude.initialized
        vb = (self._velocity_body(t)
              if self.config.centripetal_compensation and self.attitude.will_step(dt) else None)
        speed_rate, track_rate = self._track.rates(t) if vb else (0.0, None)
        self.attitude.step(t, dt, gyro, accel, delay, accel_usable=self._usable["accel"],
                           velocity_body=vb, speed_rate_m_s2=speed_rate,
                           track_rate_rad_s=track_rate if delay > 0.0 else None,
                           raw_accel=raw_accel)
        if not was_init:
            return
        pos = self.position
        if not pos.initialized or dt <= 0.0:
            return
        # pre-integrate to position_rate_hz: mean specific force and corrected rate
        b = self.attitude.ekf.bias
        acc = self._pos_acc  # (unrolled: this runs at every IMU sample)
        acc[0] += raw_accel[0] * dt
        acc[1] += raw_accel[1] * dt
        acc[2] += raw_accel[2] * dt
        acc[3] += (gyro[0] - b[0]) * dt
        acc[4] += (gyro[1] - b[1]) * dt
        acc[5] += (gyro[2] - b[2]) * dt
        self._pos_dt += dt
        if self._pos_dt < 0.999 / self.config.position_rate_hz:
            return
        span = self._pos_dt
        mean_f = (acc[0] / span, acc[1] / span, acc[2] / span)
        mean_w = (acc[3] / span, acc[4] / span, acc[5] / span)
        self._pos_acc = [0.0] * 6
        self._pos_dt = 0.0
        pos.predict(mean_f, None, mean_w, span, dcm_from_quat(self.attitude.attitude_quat()))
        if not self._gnss_outage(t):
            # 10 s average of v_y^b, v_z^b while GNSS is valid (held in outages)
            k = min(span / 10.0, 1.0)
            _, vy, vz = pos.velocity_body
            hy, hz = self._held_vyz
            self._held_vyz = (hy + k * (vy - hy), hz + k * (vz - hz))
        if self._gnss_outage(t):
            period = 1.0 / self.config.perfect_measurement_rate_hz
            if self._last_perfect_s is None or t - self._last_perfect_s >= period * 0.999:
                target = self._held_vyz if self.config.perfect_measurement_hold else (0.0, 0.0)
                pos.update_perfect(self.config.perfect_measurement_r_m_s, t, target)
                self._last_perfect_s = t
                self.counters["perfect_updates"] += 1

    def _velocity_body(self, t: float):
        """Body-frame velocity for the centripetal term: the latest GNSS velocity
        (≤ gnss_timeout_s old) rotated with the current attitude, else the
        position EKF's v^b, else None."""
        gv = self._last_gnss_vel
        att = self.attitude.attitude() if self.attitude.initialized else None
        if (gv is not None and att is not None and self.attitude.ekf.heading_initialized
                and t - gv[0] <= self.config.gnss_timeout_s):
            if ((self.config.att_wind_states or self._yaw_wind_sigma is not None)
                    and math.hypot(gv[1][0], gv[1][1]) > 3.0):
                # keep the track-aligned ground velocity (no lateral part), as with
                # eq. (18) as printed; rotating it with the now crab-free ψ gives a
                # lateral term that measured worse (docs/ekf.md)
                att = (att[0], att[1], math.atan2(gv[1][1], gv[1][0]))
            else:  # C_n^b v^n with the attitude's own quaternion (no trig)
                return quat_rotate_inverse(self.attitude.attitude_quat(), gv[1])
            (c00, c01, c02), (c10, c11, c12), (c20, c21, c22) = dcm_body_to_ned(*att)
            n, e, d = gv[1]
            return (c00 * n + c10 * e + c20 * d, c01 * n + c11 * e + c21 * d, c02 * n + c12 * e + c22 * d)
        if self.position.initialized:
            return self.position.velocity_body
        return None

    def _gnss_heading(self, t: float, vel, cache: SensorCache):
        """(ψ measurement, air) for the attitude filter. With wind states and a fresh,
        healthy true airspeed: air = (v_N, v_E, V_h), V_h = √(TAS² − v_D²), fused as a
        velocity. Without airspeed: ψ from the air-relative velocity once the wind is
        known (1-σ below ``att_wind_release_m_s``), else the track (eq. 18 as printed)."""
        course = math.atan2(vel[1], vel[0])  # eq. (18)
        wind = self.attitude.ekf.wind_ne
        if wind is None:
            return self._circle_heading(course, vel), None
        tas = cache.true_airspeed
        vd = vel[2] or 0.0
        if tas is not None and abs(t - tas[0]) <= 1.0 and self._usable["airspeed"]:
            vh2 = tas[1] * tas[1] - vd * vd
            if vh2 > self.config.heading_min_speed_m_s ** 2:
                return course, (vel[0], vel[1], math.sqrt(vh2))
        wn, we, sigma = wind
        if (sigma <= self.config.att_wind_release_m_s
                and math.hypot(vel[0] - wn, vel[1] - we) > self.config.heading_min_speed_m_s):
            return math.atan2(vel[1] - we, vel[0] - wn), None
        return course, None

    def _to_position_time(self, gps: GpsSample, ned, vel):
        """The fix moved to the position EKF's state time with its velocity, as
        ``gnss_delay_s`` does for the receiver's own lag (docs/ekf.md "Late
        measurements"): forward when it arrived after newer IMU samples (released on
        arrival), back by the IMU pre-integration not yet predicted when in order."""
        if self._last_imu_s is None or not self.config.fuse_late_at_own_time:
            return ned
        late = (self._last_imu_s - self._pos_dt) - gps.time_s  # state time - fix time
        if late == 0.0 or abs(late) > self.config.max_output_age_s:
            return ned
        if vel is None:
            if not self.position.initialized:
                return ned
            vel = self.position.velocity_ned()
        if late > 0.0:
            self.counters["gnss_late"] += 1
        return (ned[0] + vel[0] * late, ned[1] + vel[1] * late, ned[2] + (vel[2] or 0.0) * late)

    def _circle_heading(self, course: float, vel) -> float:
        """ψ of the air-relative velocity with the circle-fit wind (§2.7,
        :mod:`.wind_circle`) once it is released, else the course (eq. 18); keeps
        the wind's share of σψ for the diagnostics (None while on the course)."""
        self._yaw_wind_sigma = None
        if not self.config.att_wind_circle:
            return course
        air = self.circle_wind.heading(vel[0], vel[1], self.config.heading_min_speed_m_s)
        if air is None:
            return course
        self._yaw_wind_sigma = air[1]
        return air[0]

    def _fix_lateness(self, gps: GpsSample) -> float:
        """How much earlier than its stamp the fix is valid (docs/ekf.md "GNSS time
        stamps"): measured (:mod:`.fix_lateness`) once known, else
        ``gnss_arrival_delay_s`` for a fix timed at its arrival."""
        if math.isfinite(gps.time_s):
            lag = self.fix_lag.add_fix(gps)
            if lag is not None:
                return lag
        if gps.time_from_arrival:
            self.counters["gnss_arrival_timed"] += 1
            return self.config.gnss_arrival_delay_s
        return 0.0

    def _gnss_outage(self, t: Optional[float]) -> bool:
        if t is None or not self.position.initialized:
            return False
        return self._last_gnss_s is None or t - self._last_gnss_s > self.config.gnss_timeout_s

    # ------------------------------------------------------------------- GPS
    def _on_gps(self, gps: GpsSample, cache: SensorCache) -> None:
        if not self._usable["gps"] or not gps.has_fix:
            return
        lag = self._fix_lateness(gps)
        if lag > 0.0:  # valid that much earlier: fused as a late fix from here on
            gps = dataclasses.replace(gps, time_s=gps.time_s - lag)
        if gps.lat_rad is None or gps.lon_rad is None or gps.alt_msl_m is None:
            return
        if not _finite((gps.lat_rad, gps.lon_rad, gps.alt_msl_m, gps.time_s)):
            self.counters["bad_samples"] += 1
            return
        vel = gnss_velocity_ned(gps)
        if vel is not None and not _finite(v for v in vel if v is not None):
            self.counters["bad_samples"] += 1
            vel = None
        att = self.attitude
        if vel is not None:
            v3 = tuple(0.0 if v is None else v for v in vel)
            self._last_gnss_vel = (gps.time_s, v3)
            self._track.add(gps.time_s, v3)
            if self.config.att_wind_circle:
                self.circle_wind.update(gps.time_s, v3[0], v3[1])
        if vel is not None:
            att.gnss_velocity(gps.time_s, vel, gps.speed_acc_m_s)
        if vel is not None and att.initialized:
            speed = math.hypot(vel[0], vel[1])  # eq. (19)
            if speed > self.config.heading_min_speed_m_s:
                heading, air = self._gnss_heading(gps.time_s, vel, cache)
                att.heading(gps.time_s, heading, air)
        if self._ltp is None:
            self._ltp = LocalTangentPlane(gps.lat_rad, gps.lon_rad, gps.alt_msl_m)
        ned = self._ltp.to_ned(gps.lat_rad, gps.lon_rad, gps.alt_msl_m)
        lag = self.config.gnss_delay_s
        if lag > 0.0 and vel is not None:
            ned = (ned[0] + vel[0] * lag, ned[1] + vel[1] * lag,
                   ned[2] + (vel[2] or 0.0) * lag)
        if not self.validator.check(gps.time_s, ned):  # eq. (27-28)
            self.counters["gnss_rejected"] += 1
            return
        self.counters["gnss_accepted"] += 1
        ned = self._to_position_time(gps, ned, vel)
        cfg = self.config
        std_h = gps.h_acc_m if gps.h_acc_m is not None and gps.h_acc_m > 0 else cfg.gnss_r_pos_m
        std_v = gps.v_acc_m if gps.v_acc_m is not None and gps.v_acc_m > 0 else cfg.gnss_r_alt_m
        pos = self.position
        if not pos.initialized:
            if not (att.initialized and att.ekf.heading_initialized):
                return  # body velocity needs a heading: wait for it
            v0 = vel if vel is not None else (0.0, 0.0, 0.0)
            v0 = tuple(0.0 if v is None else v for v in v0)
            pos.initialize(ned, v0, att.attitude(), std_h, 1.0)
            self._last_gnss_s = gps.time_s
            return
        pos.update_position(ned, std_h, std_v, gps.time_s)
        if vel is not None and vel[2] is not None:
            std_vd = (gps.speed_acc_m_s if gps.speed_acc_m_s is not None and gps.speed_acc_m_s > 0
                      else cfg.gnss_r_vel_down_m_s)
            pos.update_down_velocity(vel, std_vd, gps.time_s)
        self._last_gnss_s = gps.time_s
