"""The frontend's input builder: samples in, one :class:`~.base.Inputs` per epoch out.

Everything the estimators read is kept here between epochs: the source-locked
airspeed/altitude/GPS streams and their windowed derivatives, the low-passed raw
IMU, the in-flight compass calibrations (:mod:`.mag_calibration`) and the
gyro-propagated hardware AHRS (:mod:`.ahrs_provider`). :meth:`InputBuilder.build`
turns that state into the epoch's :class:`~.base.Inputs`, leaving a field ``None``
when its signal is absent, stale, or its sensor is not ``frame.usable``.

Magnetometer headings for dΨ_M/dt (§2.5) are levelled with the previous epoch's
virtual roll/pitch (queued and levelled in one batch when read, when the levelling
attitude is about to change or before the heading window resets: the same numbers as
sample by sample, since that attitude is fixed between epochs) (low-passed when analytical), which
the frontend hands back through :meth:`InputBuilder.after_epoch`. Every compass
stream is calibrated against the trusted AHRS and the best-fitting one is used.
Without a real pre-filter output the raw IMU is low-passed (``imu_lowpass_tau_s``).
"""

from __future__ import annotations

import math
from typing import Dict, Optional, Tuple

from ..core import EpochFrame, SensorCache
from ..physics import RHO0, finite, pressure_altitude_m, tilt_compensated_headings
from ..physics import air_density_kg_m3 as density_kg_m3
from ..samples import AirDataSample, AttitudeSample, GpsSample, ImuSample, MagSample
from .ahrs_provider import AHRS_SOURCES, AhrsTracker
from .base import Inputs
from .config import EstimatorsConfig
from .mag_calibration import MagCalibrator
from .signals import SharedTimes, WindowDerivative


_UNSEEN = object()
#: compass samples held before they are levelled anyway (no epoch read them)
MAX_MAG_PENDING = 64
_isfinite = math.isfinite


def _finite3(v) -> bool:
    x, y, z = v
    if x.__class__ is float and y.__class__ is float and z.__class__ is float:
        return _isfinite(x) and _isfinite(y) and _isfinite(z)  # finite(), without 3 calls
    return finite(x) and finite(y) and finite(z)


class _SourceLock:
    """Follow one message source for a field (VFR_HUD vs SCALED_PRESSURE …), so a
    derivative never mixes sources. A higher-priority source takes over at once
    (e.g. the 10 Hz pitot pressure over the 2.5 Hz VFR_HUD airspeed); otherwise move
    to another source only when the current one falls silent."""

    __slots__ = ("source", "priority", "last_t", "silence_s")

    def __init__(self, silence_s: float = 2.0):
        self.source = None
        self.priority = -1
        self.last_t = -math.inf
        self.silence_s = silence_s

    def accept(self, source: str, t: float, priority: int = 0):
        """True: same source; None: accepted as a new source (reset); False: ignore."""
        if source == self.source:
            self.last_t = t
            return True
        if (self.source is None or priority > self.priority
                or t - self.last_t > self.silence_s):
            self.source, self.priority, self.last_t = source, priority, t
            return None
        return False


class InputBuilder:
    """Keeps the signals the estimators need between epochs and builds each epoch's Inputs."""

    def __init__(self, config: EstimatorsConfig):
        self.cfg = c = config
        self.ahrs = AhrsTracker(c.ahrs_max_age_s, c.ahrs_gyro_propagation)
        # one air-data message feeds TAS and altitude, one fix course and velocity:
        # their windows hold the same times, their fits share the time part
        air, gnss = SharedTimes(), SharedTimes()
        self.d_tas = WindowDerivative(c.derivative_window_s, c.derivative_order, shared=air)
        self.d_alt = WindowDerivative(c.derivative_window_s, c.derivative_order, shared=air)
        self.d_course = WindowDerivative(c.rate_window_s, c.rate_order, angle=True, shared=gnss)
        self.d_mag = WindowDerivative(c.mag_rate_window_s, c.mag_rate_order, angle=True)
        self.d_vn = WindowDerivative(c.gps_accel_window_s, c.gps_accel_order, shared=gnss)
        self.d_ve = WindowDerivative(c.gps_accel_window_s, c.gps_accel_order, shared=gnss)
        self._tas_lock, self._alt_lock, self._gps_lock = _SourceLock(), _SourceLock(), _SourceLock()
        self._tas = None  # (t, tas, ias)
        self._ias_report = None  # (t, ias) last IAS reported by the autopilot
        self._pitot_k = math.sqrt(2.0 / RHO0)  # IAS = k·√Δp
        self._gps: Optional[GpsSample] = None
        self._mag = None  # (t, calibrated field) of the compass in use
        #: (t, calibrated field) of the compass in use since the last flush: levelled and
        #: differentiated as one batch when d_mag is read or the levelling attitude
        #: changes (all of them share that attitude, fixed between two epochs)
        self._mag_pending: list = []
        self._prev = {"roll": None, "pitch": None}
        self._level_att = (None, None)
        self._level_t = None
        self._imu_lp = None  # (t, f, w) low-passed raw IMU
        self._level_sigma = 0.0  # σ of the roll that levels the compass
        self._mag_cals: Dict[Tuple[str, int], MagCalibrator] = {}  # (source, instance)
        self._mag_key: Optional[Tuple[str, int]] = None
        self._mag_cal_used = False
        self.mag_cal: Optional[MagCalibrator] = None  # the calibration in use
        self._ahrs_trusted = False  # previous epoch's verdict, for learning in observe
        self.bad_samples = 0
        #: sample type -> its observer (None: nothing to take)
        self._observers: Dict[type, object] = {}
        #: called with (t, gyro) of every primary-IMU sample after the AHRS tracker
        #: (the frontend's output predictor)
        self.gyro_listener = None

    @property
    def ahrs_trusted(self) -> bool:
        """This epoch's AHRS is present, usable and (if propagated) gyro-propagated."""
        return self._ahrs_trusted

    # ------------------------------------------------------------------ observe
    def observe(self, sample, cache: SensorCache) -> None:
        """Take one sample (before the cache stores it); bad input is counted."""
        handler = self._observers.get(type(sample), _UNSEEN)
        if handler is _UNSEEN:
            handler = self._observers[type(sample)] = self._observer_of(sample)
        if handler is None:
            return
        try:
            handler(sample, cache)
        except (TypeError, ValueError, ZeroDivisionError, OverflowError):
            self.bad_samples += 1  # bad input is counted, never fatal

    def _observer_of(self, sample):
        """The handler of a sample type (a subclass of a sample class: its base's)."""
        for cls, handler in ((ImuSample, self._observe_imu),
                             (AttitudeSample, self._observe_attitude),
                             (AirDataSample, self._observe_air), (GpsSample, self._observe_gps),
                             (MagSample, self._observe_mag)):
            if isinstance(sample, cls):
                return handler
        return None

    def _observe_imu(self, s: ImuSample, cache: SensorCache) -> None:
        primary = cache.primary_imu_instance
        if primary is None or primary == s.instance:
            self.ahrs.on_gyro(s.time_s, s.gyro_rad_s)
            if self.gyro_listener is not None:
                try:  # (a gyro the AHRS tracker took; its own errors are not counted)
                    self.gyro_listener(s.time_s, s.gyro_rad_s)
                except (TypeError, ValueError):
                    pass
            self._lowpass_imu(s)

    def _observe_attitude(self, s: AttitudeSample, cache: SensorCache) -> None:
        if s.source in AHRS_SOURCES:
            self.ahrs.on_attitude(s.time_s, s.roll_rad, s.pitch_rad, s.yaw_rad)

    def _lowpass_imu(self, s: ImuSample) -> None:
        """First-order low-pass of the raw IMU (``imu_lowpass_tau_s``), used while
        the pre-filter gives nothing or passes raw data through with zero delay
        (warm-up; no filter design at 10 Hz): the estimators assume quasi-steady
        flight, and one raw sample carries all the vibration."""
        f, w = s.specific_force_m_s2, s.gyro_rad_s
        if not (_finite3(f) and _finite3(w)):
            return
        lp = self._imu_lp
        tau = self.cfg.imu_lowpass_tau_s
        if lp is None or tau <= 0.0 or not 0.0 < s.time_s - lp[0] < 1.0:
            self._imu_lp = (s.time_s, tuple(f), tuple(w))
            return
        a = 1.0 - math.exp(-(s.time_s - lp[0]) / tau)
        pf, pw = lp[1], lp[2]
        self._imu_lp = (s.time_s,
                        (pf[0] + a * (f[0] - pf[0]), pf[1] + a * (f[1] - pf[1]),
                         pf[2] + a * (f[2] - pf[2])),
                        (pw[0] + a * (w[0] - pw[0]), pw[1] + a * (w[1] - pw[1]),
                         pw[2] + a * (w[2] - pw[2])))

    def _observe_air(self, s: AirDataSample, cache: SensorCache) -> None:
        # (v.__class__ is float and _isfinite(v)) or finite(v) is finite(v): the float
        # case without a call (~10 tests per air sample, 50 Hz)
        t = s.time_s
        if not ((t.__class__ is float and _isfinite(t)) or finite(t)):
            return
        ias, priority = s.ias_m_s, 0
        ias_ok = (ias.__class__ is float and _isfinite(ias)) or finite(ias)
        if ias_ok and ias > self.cfg.min_tas_m_s:
            # remember the latest reported IAS to calibrate the pitot pressure below
            self._ias_report = (t, ias)
        if not ias_ok:
            dp = s.diff_pressure_pa
            if (dp.__class__ is float and _isfinite(dp)) or finite(dp):
                # IAS from the pitot differential pressure (10 Hz in ArduPilot's
                # SCALED_PRESSURE): k·√Δp, k learned against a reported IAS (VFR_HUD,
                # which carries the autopilot's airspeed calibration), else √(2/ρ0).
                root = math.sqrt(max(dp, 0.0))
                rep = self._ias_report
                if rep is not None and t - rep[0] < 0.5 and root > 1.0:
                    self._pitot_k += 0.02 * (rep[1] / root - self._pitot_k)
                ias, priority = self._pitot_k * root, 1
                ias_ok = finite(ias)
        tas = s.tas_m_s
        if (tas.__class__ is float and _isfinite(tas)) or finite(tas):
            priority = 2
        elif ias_ok:
            rho = density_kg_m3(_air(cache, "static_pressure_pa"), _air(cache, "temperature_k"))
            tas = ias * math.sqrt(RHO0 / rho) if rho else ias
        if ((tas.__class__ is float and _isfinite(tas)) or finite(tas)) and tas >= 0.0:
            ok = self._tas_lock.accept(s.source, t, priority)
            if ok is None:
                self.d_tas.reset()
            if ok is not False:
                self._tas = (t, tas, ias if ias_ok else None)
                cache.true_airspeed = (t, tas)
                self.d_tas.add(t, tas)
        # altitude: a static pressure (true baro) is preferred over a reported altitude
        p = s.static_pressure_pa
        if (p.__class__ is float and _isfinite(p)) or finite(p):
            alt, priority = pressure_altitude_m(p), 1
        else:
            alt, priority = s.baro_alt_m, 0
        if (alt.__class__ is float and _isfinite(alt)) or finite(alt):
            ok = self._alt_lock.accept(s.source, t, priority)
            if ok is None:
                self.d_alt.reset()
            if ok is not False:
                self.d_alt.add(t, alt)

    def _observe_gps(self, s: GpsSample, cache: SensorCache) -> None:
        if s.instance != 0 or not s.has_fix:
            return
        speed, course = s.ground_speed_m_s, s.course_rad
        if s.vel_ned_m_s is not None and finite(s.vel_ned_m_s[0]) and finite(s.vel_ned_m_s[1]):
            vn, ve = s.vel_ned_m_s[0], s.vel_ned_m_s[1]
            if not finite(speed):
                speed = math.hypot(vn, ve)
            if not finite(course):
                course = math.atan2(ve, vn)
        if not (finite(speed) and finite(course)):
            return
        ok = self._gps_lock.accept(s.source, s.time_s)
        if ok is False:
            return
        if ok is None:
            self.d_course.reset()
        self._gps = s
        if s.vel_ned_m_s is not None and finite(s.vel_ned_m_s[0]) and finite(s.vel_ned_m_s[1]):
            vn, ve = s.vel_ned_m_s[0], s.vel_ned_m_s[1]
        else:
            vn, ve = speed * math.cos(course), speed * math.sin(course)
        if ok is None:
            self.d_vn.reset()
            self.d_ve.reset()
        self.d_vn.add(s.time_s, vn)
        self.d_ve.add(s.time_s, ve)
        if speed >= self.cfg.min_groundspeed_m_s:
            self.d_course.add(s.time_s, course)
        else:
            self.d_course.reset()  # course is meaningless when (nearly) stopped

    def _observe_mag(self, s: MagSample, cache: SensorCache) -> None:
        """Calibrate every compass stream against the trusted AHRS, use one.

        The stream used is the one whose calibrated model fits best (lowest
        residual), switching only for a clearly better one; without calibration,
        the first stream seen. A heading derivative never mixes two compasses.
        """
        key = (s.source, s.instance)
        cal = None
        if self.cfg.mag_calibrate:
            cal = self._mag_cals.get(key)
            if cal is None:
                cal = self._mag_cals[key] = MagCalibrator(self.cfg.mag_cal_memory_s,
                                                          self.cfg.mag_cal_min_learn_s)
            if self._ahrs_trusted and cal.wants(s.time_s):  # (it learns at ≤ 10 Hz)
                att = self.ahrs.current(s.time_s, use_gyro=True)
                if att is not None:
                    cal.update(s.time_s, s.field_gauss, *att)
        ready = cal is not None and cal.ready  # (fixed from here on: no update below)
        if self._mag_key is None:
            self._mag_key = key
        elif key != self._mag_key and ready:
            cur = self._mag_cals.get(self._mag_key)
            if cur is None or not cur.ready or cal.residual_ms < 0.5 * cur.residual_ms:
                self._mag_key = key
                self.level_pending_compass()
                self.d_mag.reset()
        if key != self._mag_key:
            return
        if ready and not self._mag_cal_used:
            self.level_pending_compass()
            self.d_mag.reset()  # do not differentiate across the calibration step
        self._mag_cal_used = ready
        self.mag_cal = cal
        field = cal.correct(s.field_gauss) if cal is not None else tuple(s.field_gauss)
        self._mag = (s.time_s, field)
        roll, pitch = self._level_att
        if roll is None or pitch is None:
            return
        pending = self._mag_pending
        pending.append(self._mag)
        if len(pending) >= MAX_MAG_PENDING:
            self.level_pending_compass()  # bounded memory when no epoch comes

    def level_pending_compass(self) -> None:
        """The pending compass samples' tilt-compensated headings into ``d_mag``, levelled
        with the attitude they were taken under (:func:`tilt_compensated_headings`)."""
        pending = self._mag_pending
        if not pending:
            return
        roll, pitch = self._level_att
        try:
            headings = tilt_compensated_headings(pending, roll, pitch)
        except (TypeError, ValueError, ZeroDivisionError, OverflowError):
            headings = []  # one at a time: each bad sample counted, as on arrival
            for t, field in pending:
                try:
                    headings += tilt_compensated_headings(((t, field),), roll, pitch)
                except (TypeError, ValueError, ZeroDivisionError, OverflowError):
                    self.bad_samples += 1
        pending.clear()
        self.d_mag.extend(headings)

    # -------------------------------------------------------- after each epoch
    def after_epoch(self, now: float, roll, pitch, from_ahrs: bool, level_sigma: float) -> None:
        """The epoch's virtual roll/pitch: next epoch's chain inputs and the compass level."""
        self._prev["roll"], self._prev["pitch"] = roll, pitch
        self.level_pending_compass()  # (levelled with the attitude they came under)
        self._update_level_attitude(now, roll, pitch, from_ahrs)
        self._level_sigma = level_sigma

    def _update_level_attitude(self, now, roll, pitch, from_ahrs):
        """Attitude used to level the magnetometer for dΨ_M/dt (§2.5).

        The AHRS attitude is used as is; an analytical one (noisy at 10 Hz) is
        low-passed with ``mag_level_tau_s`` first — levelling noise would otherwise
        be differentiated into heading-rate noise and feed back into §2.5's roll.
        """
        if roll is None or pitch is None:
            self._level_att = (None, None)
            self._level_t = None
            return
        prev_r, prev_p = self._level_att
        if from_ahrs or prev_r is None or self._level_t is None:
            self._level_att = (roll, pitch)
        else:
            dt = min(max(now - self._level_t, 0.0), 0.5)
            a = 1.0 - math.exp(-dt / self.cfg.mag_level_tau_s)
            self._level_att = (prev_r + a * (roll - prev_r), prev_p + a * (pitch - prev_p))
        self._level_t = now

    # -------------------------------------------------------------------- epoch
    def build(self, frame: EpochFrame) -> Inputs:
        """This epoch's Inputs: each field from a fresh signal of a usable sensor, else None."""
        usable, now = frame.usable, frame.time_s
        x = Inputs(now=now)
        if usable("imu"):
            self._imu_inputs(x, frame)
        self._air_inputs(x, usable)
        if usable("gps"):
            self._gps_inputs(x)
        if usable("mag"):
            self._mag_inputs(x)
        aero = frame.cache.fresh(frame.cache.aero, now, self.cfg.air_max_age_s)
        if aero is not None and finite(aero.aoa_rad):
            x.aoa = aero.aoa_rad
        self._ahrs_trusted = False
        if usable("ahrs"):
            att = self.ahrs.current(now, use_gyro=x.gyro is not None)
            if att is not None:
                x.ahrs_roll, x.ahrs_pitch, x.ahrs_heading = att
                self._ahrs_trusted = x.gyro is not None or not self.cfg.ahrs_gyro_propagation
        x.roll, x.pitch = self._prev["roll"], self._prev["pitch"]
        x.level_sigma = self._level_sigma
        if self.mag_cal is not None and self.mag_cal.ready:
            mn, me, md = self.mag_cal.x[0], self.mag_cal.x[1], self.mag_cal.x[2]
            horizontal = math.hypot(mn, me)
            if horizontal > 1e-3:
                x.tan_inclination = min(abs(md) / horizontal, 10.0)
        return x

    def _imu_inputs(self, x: Inputs, frame: EpochFrame) -> None:
        c, now = self.cfg, frame.time_s
        f = w = None
        fi = frame.cache.filtered_imu if c.use_prefiltered_imu else None
        # a zero-delay "filtered" IMU is the pre-filter passing raw data through
        # (warm-up, or no design at a 10 Hz rate): our own low-pass is better then
        if fi is not None and (fi.accel_delay_s > 0.0 or self._imu_lp is None) \
                and now - fi.time_s <= c.imu_max_age_s + fi.accel_delay_s:
            f, w, t = fi.specific_force_m_s2, fi.gyro_rad_s, fi.time_s
        elif self._imu_lp is not None and now - self._imu_lp[0] <= c.imu_max_age_s:
            f, w, t = self._imu_lp[1], self._imu_lp[2], self._imu_lp[0]
        if f is not None and frame.usable("accel") and _finite3(f):
            x.specific_force = tuple(f)
        if w is not None and frame.usable("gyro") and _finite3(w):
            x.gyro = tuple(w)
            x.gyro_age_s = max(now - t, 0.0)

    def _air_inputs(self, x: Inputs, usable) -> None:
        c, now = self.cfg, x.now
        if usable("airspeed") and self._tas is not None and now - self._tas[0] <= c.air_max_age_s:
            x.tas, x.ias = self._tas[1], self._tas[2]
            x.tas_rate = self.d_tas.rate(now, c.air_max_age_s)
        if usable("baro"):
            x.climb_rate = self.d_alt.rate(now, c.air_max_age_s)

    def _gps_inputs(self, x: Inputs) -> None:
        c, now, gps = self.cfg, x.now, self._gps
        if gps is None or now - gps.time_s > c.gps_max_age_s:
            return
        x.gps_age_s = max(now - gps.time_s, 0.0)
        v = gps.vel_ned_m_s
        if v is not None and finite(v[0]) and finite(v[1]):
            x.gps_vel_ne = (v[0], v[1])
            if len(v) > 2 and finite(v[2]):
                x.gps_vel_d = v[2]
        speed, course = gps.ground_speed_m_s, gps.course_rad
        if not finite(speed) and x.gps_vel_ne:
            speed = math.hypot(*x.gps_vel_ne)
        if not finite(course) and x.gps_vel_ne:
            course = math.atan2(x.gps_vel_ne[1], x.gps_vel_ne[0])
        x.gps_speed = speed if finite(speed) else None
        x.gps_course = course if finite(course) else None
        if x.gps_vel_ne is None and x.gps_speed is not None and x.gps_course is not None:
            x.gps_vel_ne = (x.gps_speed * math.cos(x.gps_course),
                            x.gps_speed * math.sin(x.gps_course))
        x.course_rate = self.d_course.rate(now, c.gps_max_age_s)
        an, ae = self.d_vn.rate(now, c.gps_max_age_s), self.d_ve.rate(now, c.gps_max_age_s)
        if an is not None and ae is not None:
            x.gps_accel_ne = (an[0], ae[0], math.hypot(an[1], ae[1]))

    def _mag_inputs(self, x: Inputs) -> None:
        c, now, mag = self.cfg, x.now, self._mag
        if mag is not None and now - mag[0] <= c.mag_max_age_s and _finite3(mag[1]):
            x.mag_field, x.mag_age_s = mag[1], max(now - mag[0], 0.0)
            cal = self.mag_cal
            if cal is not None and cal.ready:
                x.mag_declination = cal.declination_rad
                horizontal = math.hypot(cal.x[0], cal.x[1])
                if horizontal > 1e-3:
                    x.mag_heading_sigma = math.sqrt(cal.residual_ms) / horizontal
            x.mag_calibrating = cal is not None and not cal.ready
        self.level_pending_compass()
        x.mag_heading_rate = self.d_mag.rate(now, c.mag_max_age_s)
        if x.mag_heading_rate is not None:
            x.mag_heading_rate_lag_s = max(now - self.d_mag.eval_time, 0.0)


def _air(cache: SensorCache, name: str):
    entry = cache.air.get(name)
    return entry[1] if entry else None
