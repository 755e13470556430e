"""Delayed-accelerometer fusion (thesis ch. 8 §8.3, eq. 8.1-8.3).

The pre-filtered accelerometer is late by the pre-filter's known, variable delay
τ. Fusing it with current gyro data would compare a past gravity direction with a
present attitude. Following Fig. 8.1:

1. A *time-delayed* attitude/bias estimator (the attitude EKF of eq. 15-17, here
   eq. 8.1-8.3) runs at ``t - τ``: it is fed the gyro delayed by the same τ,
   ``ω(t - τ) = ω(t)·e^{-τs}`` (eq. 8.1), from a ring buffer, and the delayed
   accelerometer. Its clock never runs backwards: when τ shrinks it waits.
   GNSS headings are queued and fused when the delayed clock reaches their time,
   so every measurement meets the state of its own instant; with a fusion horizon
   H (``att_fusion_horizon_s``, fusion_horizon.py) the clock runs max(τ, H) behind
   and the GNSS gravity and accelerometer wait for it too.
2. The delayed attitude and gyro bias are fed forward to a *real-time* attitude
   propagation driven by the bias-compensated current gyro. Instead of
   re-integrating the buffer every step (O(τ·rate)), a free-running quaternion
   ``q_raw`` is integrated with ω - b and stored with each sample; the current
   attitude is the delayed one carried forward by the gyro increment over the
   last τ seconds:

       q(t) = q_del(t - τ) ⊗ q_raw(t - τ)* ⊗ q_raw(t)

   which equals re-integration from ``t - τ`` exactly (up to the bias having been
   slightly different while ``q_raw`` was integrated).

With τ = 0 the buffer holds one sample, the increment is the identity and the
estimator is step for step the undelayed dual-structure attitude EKF.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Deque, List, Optional, Sequence, Tuple

from .attitude import AttitudeEkf, Innovation
from .config import EkfConfig
from .dynamics import DynamicsDetector
from .fusion_horizon import ACCEL, GRAVITY, HorizonQueue
from .gnss_gravity import GnssGravity, quat_rotate_inverse, triad
from .kinematics import compensation_rates, remove_kinematic_acceleration
from .late import MAX_LATE_S, RawAttitudeHistory, heading_change
from .preintegration import FilterRateAccumulator, FilterStep, RateIntegral
from .rate_forecast import RateForecast
from .rotations import (Quat, euler_from_quat, quat_conj_mul, quat_from_euler,
                        quat_from_rotvec, quat_mul, quat_mul_rotvec, quat_normalize)


class DelayedAttitudeEstimator:
    """Attitude EKF at ``t - τ`` + real-time propagation (Fig. 8.1)."""

    #: tolerance when matching the delayed clock to buffered sample times, s
    TIME_EPS = 1e-6

    def __init__(self, config: EkfConfig = EkfConfig()) -> None:
        self.config = config
        self.ekf = AttitudeEkf(config)
        self.detector = DynamicsDetector(config)
        self._gravity = (GnssGravity.from_config(config)
                         if config.att_gnss_gravity or config.init_from_gnss else None)
        #: pre-integration to filter_rate_hz (preintegration.py)
        self._acc = FilterRateAccumulator(config.filter_rate_hz)
        #: raw-rate integral for the ω × v term of a filtered accelerometer (only used then)
        self._rates = RateIntegral(2.0 * config.max_delay_s + 0.5) if config.compensate_filtered_accel else None
        #: the delayed clock runs at least this far behind the IMU (fusion_horizon.py)
        self._horizon_s = config.att_fusion_horizon_s
        self._queue = HorizonQueue()
        #: the rate that carries the output to an epoch (attitude_at; rate_forecast.py)
        self._forecast = RateForecast(config.output_rate_memory_s)
        self.reset()

    def reset(self) -> None:
        self.ekf.initialized = False
        self.ekf.heading_initialized = False
        self.detector.reset()
        self._buffer: Deque[FilterStep] = deque()
        #: q_raw at the steps the delayed clock passed: late measurements (late.py)
        self._past = RawAttitudeHistory()
        self._queue.clear()
        self._headings: Deque[Tuple[float, float]] = deque()
        self._q_raw: Quat = (1.0, 0.0, 0.0, 0.0)
        self.delayed_time_s: Optional[float] = None
        self.time_s: Optional[float] = None
        self.delay_s = 0.0
        self.accel_aiding = False
        self.accel_updates = 0
        self.accel_rejected = 0
        self.heading_updates = 0
        self.late_headings = 0
        self.stale_accel = 0
        self._acc.restart(self._q_raw)
        self._last_span = 0.0
        self._last_gyro = None
        self._last_f = None
        self._last_dw: Optional[float] = None
        self._last_h = 0.0
        self._accel_usable = True
        self.gravity_updates = 0
        self.gravity_rejected = 0
        #: how the current run of the filter started: "accel" (steady window) or "gnss"
        self.init_source: Optional[str] = None
        if self._gravity is not None:
            self._gravity.reset()
        self._attitude_cache = None
        self._forecast.reset()
        if self._rates is not None:
            self._rates.restart(None)

    @property
    def initialized(self) -> bool:
        return self.ekf.initialized

    @property
    def bias(self) -> tuple:
        return self.ekf.bias

    # ---------------------------------------------------------------- inputs
    def step(self, time_s: float, dt: float, gyro: Sequence[float],
             accel: Optional[Sequence[float]], accel_delay_s: float,
             accel_usable: bool = True,
             velocity_body: Optional[Sequence[float]] = None,
             speed_rate_m_s2: float = 0.0,
             track_rate_rad_s: Optional[float] = None,
             raw_accel: Optional[Sequence[float]] = None) -> None:
        """One primary-IMU sample.

        ``gyro`` is the current (undelayed) rate; ``accel`` the specific force that
        was valid at ``time_s - accel_delay_s`` (the pre-filter output), or None;
        ``raw_accel`` the current, unfiltered one (for the GNSS-gravity integral;
        defaults to ``accel`` when the delay is 0);
        ``velocity_body`` (m/s, body), ``speed_rate_m_s2`` (dV/dt along the velocity) and
        ``track_rate_rad_s`` (dχ/dt of the GNSS ground track) drive the optional kinematic
        compensation (``EkfConfig.centripetal_compensation``, kinematics.py).
        """
        gyro = (float(gyro[0]), float(gyro[1]), float(gyro[2]))
        delay = min(max(accel_delay_s, 0.0), self.config.max_delay_s)
        self.delay_s = delay
        self._accel_usable = accel_usable
        if raw_accel is None and delay <= 0.0:
            raw_accel = accel
        last = self._last_gyro if self._last_gyro is not None else gyro
        last_f = self._last_f if self._last_f is not None else raw_accel
        self._last_gyro = gyro
        self._last_f = raw_accel
        initialized = self.ekf.initialized
        # Long intervals (low-rate telemetry) are integrated in sub-steps of at most
        # max_substep_s with the rate interpolated linearly between the two samples
        # (gyro_trapezoidal; else held at the current sample): the trapezoidal rule
        # per sub-step, and the EKF covariance is propagated through every sub-step,
        # so Q grows with the true interval (docs/ekf.md "Long IMU intervals").
        n = max(1, int(math.ceil(dt / self.config.max_substep_s - 1e-9))) if dt > 0.0 else 1
        h = dt / n
        t_start = time_s - dt
        # The rate's path between two samples is unknown: if its change Δω happens
        # anywhere in the interval (uniformly), the integrated angle error of the
        # linear interpolation has RMS |Δω|·dt/√12 — process noise of this step,
        # negligible at high rates, dominant at 2.5 Hz (the σ must say so)
        d0, d1, d2 = gyro[0] - last[0], gyro[1] - last[1], gyro[2] - last[2]
        dw2 = d0 * d0 + d1 * d1 + d2 * d2
        if dt > 0.0:
            self._last_dw, self._last_h = math.sqrt(dw2), dt
        self._forecast.add(gyro, dt)
        # (only for intervals that are sub-stepped: at faster rates the path is
        # sampled and A.2's white process noise covers it; a single large Δω there
        # is a glitch or noise, not an unknown path)
        q_interp = self.config.att_q_interp_scale * dw2 * dt * dt / 12.0 / n if n > 1 else 0.0
        stepped = False
        gravity = self._gravity if raw_accel is not None and last_f is not None else None
        if n == 1 and initialized and self.config.gyro_trapezoidal:
            # the common case at IMU rates above 20 Hz, written out (the loop below
            # with k = 0, n = 1: the same arithmetic)
            g = (last[0] + 0.5 * (gyro[0] - last[0]), last[1] + 0.5 * (gyro[1] - last[1]),
                 last[2] + 0.5 * (gyro[2] - last[2]))
            stepped = self._propagate(time_s, dt, g, q_interp)
            if gravity is not None:
                gravity.add_imu(time_s, dt, (last_f[0] + 1.0 * (raw_accel[0] - last_f[0]),
                                             last_f[1] + 1.0 * (raw_accel[1] - last_f[1]),
                                             last_f[2] + 1.0 * (raw_accel[2] - last_f[2])), self._q_raw)
            n = 0  # done
        for k in range(n):
            if self.config.gyro_trapezoidal:
                w = (k + 0.5) / n
                g = (last[0] + w * (gyro[0] - last[0]), last[1] + w * (gyro[1] - last[1]),
                     last[2] + w * (gyro[2] - last[2]))
            else:
                g = gyro
            t_k = time_s if k == n - 1 else t_start + (k + 1) * h
            if initialized:
                stepped |= self._propagate(t_k, h, g, q_interp)
            elif h > 0.0:  # before the start: the free gyro quaternion only (b = 0)
                self._q_raw = quat_normalize(quat_mul(self._q_raw, quat_from_rotvec(
                    g[0] * h, g[1] * h, g[2] * h)))
            if gravity is not None:
                wf = (k + 1) / n  # (as written: a + 1·(b − a) is not always b in floats)
                f = (last_f[0] + wf * (raw_accel[0] - last_f[0]), last_f[1] + wf * (raw_accel[1] - last_f[1]),
                     last_f[2] + wf * (raw_accel[2] - last_f[2]))
                gravity.add_imu(t_k, h, f, self._q_raw)
        if not initialized:
            self.time_s = time_s
            self._try_initialize(time_s, gyro, accel)
            return
        if not stepped:
            self._fuse_gnss_gravity()
            return
        span = self._last_span
        # advance the delayed estimator to t - max(τ, H) with equally delayed gyro
        # (eq. 8.1-8.2; H = att_fusion_horizon_s, fusion_horizon.py)
        target = time_s - max(delay, self._horizon_s)
        while len(self._buffer) > 1 and self._buffer[1].time_s <= target + self.TIME_EPS:
            done = self._buffer.popleft()
            self._past.add(done.time_s, done.q_raw)
            entry = self._buffer[0]
            self.ekf.predict(entry.gyro, entry.dt, entry.q_extra)
            self.delayed_time_s = entry.time_s
            self._feed_detector_gyro(entry)
            self._fuse_headings()
            self._fuse_due()
        # delayed accelerometer measurement (eq. 8.3), gated by the detector
        self.accel_aiding = self.accel_aiding and self._horizon_s > 0.0  # else: per step
        if accel is not None:
            accel_time = time_s - delay
            if accel_time < self.delayed_time_s - max(span, self.TIME_EPS) * 1.5:
                self.stale_accel += 1  # the delay shrank: sample older than the state
                self._fuse_gnss_gravity()
                return
            if velocity_body is not None and self.config.centripetal_compensation:
                rates = compensation_rates(
                    self.ekf, delay, track_rate_rad_s,
                    lambda: self._rates.mean(time_s - 2.0 * delay, time_s, self._buffer[0].gyro),
                    self._buffer[0].gyro, self.config.compensate_filtered_accel)
                accel = remove_kinematic_acceleration(accel, rates, velocity_body, speed_rate_m_s2)
            if self._horizon_s > 0.0:
                self._queue.push(accel_time, ACCEL, (accel, accel_usable))
            else:
                self._fuse_accel(accel, accel_usable)
        self._fuse_gnss_gravity()

    def _fuse_accel(self, accel, usable: bool) -> None:
        """Eq. (17) at the delayed clock, when the dynamics detector (eq. 20-22) passes."""
        fx, fy, fz = accel
        self.detector.update_accel(self.delayed_time_s, math.sqrt(fx * fx + fy * fy + fz * fz))
        steady = self.detector.evaluate(self.delayed_time_s)
        if (steady and usable and not self.config.accel_aiding_with_gnss_gravity
                and self._gravity_fresh()):
            # the GNSS-gravity measurement carries this information (and more):
            # the accelerometer aids through it; eq. (17) would count it twice
            self.accel_aiding = True
            steady = False
        if steady and usable:
            if self.ekf.update_accel(accel, self.delayed_time_s,
                                     self.config.att_accel_gate_nis) is not None:
                self.accel_updates += 1
                self.accel_aiding = True
            else:
                self.accel_rejected += 1

    def _fuse_due(self) -> None:
        """The held measurements the delayed clock has reached (fusion_horizon.py)."""
        if not self._queue:
            return
        for kind, payload in self._queue.pop_due(self.delayed_time_s + self.TIME_EPS):
            if kind == ACCEL:
                self.accel_aiding = False
                self._fuse_accel(*payload)
            else:
                self._fuse_increment(payload)

    def _propagate(self, time_s: float, dt: float, gyro, q_extra: float = 0.0) -> bool:
        """Real-time propagation over one (sub-)step with the mean rate ``gyro``;
        True when a filter step was queued (pre-integrated to ``filter_rate_hz``,
        preintegration.py: the rotation over the step is the composed ``q_raw``)."""
        b = self.ekf.bias
        self._q_raw = quat_mul_rotvec(self._q_raw, (gyro[0] - b[0]) * dt, (gyro[1] - b[1]) * dt,
                                      (gyro[2] - b[2]) * dt)
        self.time_s = time_s
        if self._rates is not None:
            self._rates.add(time_s, gyro, dt)
        acc = self._acc
        if not acc.count and dt >= acc.period_s * 0.999 and dt > 0.0:
            # one (sub-)sample covers the filter period (every IMU rate ≤ filter_rate_hz):
            # the step is its own rate and interval, as add + take would give (there
            # as (ω·dt)/dt, which may differ from ω in the last bit)
            acc.q_start = self._q_raw  # (take's restart: nothing else was pending)
            self._buffer.append(FilterStep(time_s, gyro, dt, self._q_raw, q_extra))
            self._last_span = dt
            return True
        if not acc.add(gyro, dt, q_extra):
            return False
        mean_gyro, span, q_pending = acc.take(self._q_raw, b)
        self._buffer.append(FilterStep(time_s, mean_gyro, span, self._q_raw, q_pending))
        self._last_span = span
        return True

    def gnss_velocity(self, time_s: float, vel_ned, sigma_v: Optional[float] = None) -> None:
        """A GNSS velocity (NED, v_D may be None) for the gravity aiding and the start."""
        if self._gravity is not None:
            self._gravity.add_velocity(time_s, vel_ned, sigma_v)
            if self.config.fuse_late_at_own_time and self.ekf.initialized:
                self._fuse_gnss_gravity()  # a late fix the IMU integral covers: now

    def _start(self, time_s: float, gyro) -> None:
        self.detector.reset()
        self._buffer.clear()
        self._past.clear()
        self._queue.clear()
        self._buffer.append(FilterStep(time_s, gyro, 0.0, self._q_raw))
        self.delayed_time_s = time_s
        self.time_s = time_s
        if self._rates is not None:
            self._rates.restart(time_s)
        self._acc.restart(self._q_raw)

    def _try_initialize(self, time_s: float, gyro, accel) -> None:
        """Start on the first steady accelerometer window (thesis) or, sooner, on
        the GNSS gravity direction + ground velocity (TRIAD, issue 13)."""
        if accel is not None and (not self.config.init_requires_steady
                                  or self.detector.steady_at_rest(time_s, gyro, accel)):
            self.ekf.initialize(accel)
            self._start(time_s, gyro)
            self.init_source = "accel"
            return
        if self._gravity is None:
            return
        for inc in self._gravity.increments(time_s):
            if (not self.config.init_from_gnss
                    or math.hypot(inc.velocity[0], inc.velocity[1]) <= self.config.heading_min_speed_m_s):
                continue  # eq. (19): the track gives no heading below 3 m/s
            att = triad(quat_rotate_inverse(self._q_raw, inc.f_raw), inc.w_ned, inc.velocity)
            if att is None:
                continue
            g = math.sqrt(sum(v * v for v in inc.w_ned))
            var = float(inc.cov_ned[0, 0]) + self.config.att_gnss_gravity_r_accel_m_s2 ** 2
            sigma_tilt = max(math.sqrt(var) / g, self.config.att_q_angle_deg * math.pi / 180.0)
            self.ekf.set_attitude(*att, sigma_tilt, math.radians(self.config.init_gnss_yaw_sigma_deg))
            self._start(time_s, gyro)
            self.init_source = "gnss"
            return

    def _gravity_fresh(self) -> bool:
        last = self.ekf.last_gravity
        return last is not None and self.delayed_time_s - last.time_s < 1.0

    def _fuse_gnss_gravity(self) -> None:
        """Fuse the GNSS intervals the IMU integral now covers (eq. 2 of gnss_gravity);
        with a fusion horizon, once the delayed clock reaches each one's time."""
        if self._gravity is None:
            return
        increments = self._gravity.increments(self.time_s)
        if self._horizon_s > 0.0:
            for inc in increments:
                self._queue.push(inc.time_s, GRAVITY, inc)
            if self.ekf.initialized and self._buffer:
                self._fuse_due()
            return
        for inc in increments:
            self._fuse_increment(inc)

    def _fuse_increment(self, inc) -> None:
        if not (self.config.att_gnss_gravity and self._accel_usable
                and self.ekf.initialized and self._buffer):
            return
        # eq. (2) holds at any instant whose q_raw is known: the delayed clock's
        f_body = quat_rotate_inverse(self._buffer[0].q_raw, inc.f_raw)
        if self.ekf.update_gnss_gravity(f_body, inc.w_ned, inc.cov_ned, self.delayed_time_s,
                                        self.config.att_gnss_gravity_gate_nis, inc.dt) is None:
            self.gravity_rejected += 1
        else:
            self.gravity_updates += 1

    def heading(self, time_s: float, heading_rad: float, air=None) -> None:
        """A GNSS-velocity heading (eq. 18) valid at ``time_s``; fused once the
        delayed clock reaches it, or at once (moved to the clock's time) if late. ``air = (v_N, v_E, V_h)``: fuse the velocity with
        the wind states instead (``AttitudeEkf.update_air_velocity``)."""
        if not self.ekf.initialized:
            return
        if self._headings and time_s < self._headings[-1][0]:
            return
        self._headings.append((time_s, heading_rad, air))
        if len(self._headings) > 64:
            self._headings.popleft()
        if (self.config.fuse_late_at_own_time and self.delayed_time_s is not None
                and time_s <= self.delayed_time_s + self.TIME_EPS):
            self._fuse_headings()  # arrived after the delayed clock passed it: fuse now

    # --------------------------------------------------------------- outputs
    def attitude(self) -> Optional[Tuple[float, float, float]]:
        """Current (not delayed) roll, pitch, yaw (yaw meaningful only once the
        heading is initialised)."""
        if not self.ekf.initialized or not self._buffer:
            return None
        key = (self._q_raw, self.delayed_time_s, self.ekf.revision)
        if self._attitude_cache is not None and self._attitude_cache[0] == key:
            return self._attitude_cache[1]
        value, q_now = self._attitude_now()
        self._attitude_cache = (key, value, q_now)
        return value

    def attitude_quat(self) -> Optional[Quat]:
        """The current attitude as its quaternion (body → NED; ±, to rounding, the
        quaternion of :meth:`attitude`'s angles), or None."""
        return None if self.attitude() is None else self._attitude_cache[2]

    def attitude_at(self, time_s: float) -> Optional[Tuple[float, float, float]]:
        """The attitude carried from the last IMU sample to ``time_s`` (an output epoch
        between IMU samples): eq. (16)'s propagation over the gap,
        ``q(t) = q(t_k) ⊗ exp(½ r)``, r the Gauss-Markov rate forecast of
        rate_forecast.py (the last bias-corrected rate held, ``r = (ω_k − b)·(t − t_k)``,
        until it has its moments or with ``output_rate_memory_s = 0``).

        At 2.5 Hz IMU and 4 Hz GNSS most epochs lie 0.1-0.4 s after the last IMU
        sample; holding the attitude there is a roll error of ω·Δt (real alfa_2hz
        flight: 2.1° roll RMS at IMU times, 4.4° 0.3-0.4 s after). A rate held constant is the
        least-squares forecast only for a random-walk rate; a body rate is mean-reverting,
        so the forecast decays it as the gyro's own correlation says. The error variance
        (:meth:`extrapolation_variance`) is still that of the held rate: not a bound for
        ~10 s after a sustained change of rate (a turn entry), while the forecast's 60 s
        mean lags (review21a F3; the Gauss-Markov variance would be). Never further back
        in time than the last sample (then the last attitude)."""
        value = self.attitude()
        gap = time_s - self.time_s if value is not None and self.time_s is not None else 0.0
        if gap <= 0.0 or self._last_gyro is None:
            return value
        q_now = quat_from_euler(*value)
        q = quat_mul(q_now, quat_from_rotvec(*self._forecast.rotation(self._last_gyro, self.ekf.bias, gap)))
        return euler_from_quat(quat_normalize(q))

    def extrapolation_variance(self, time_s: float) -> float:
        """Angle variance (rad²) added by :meth:`attitude_at` at ``time_s``: the rate
        changes by about the last sample-to-sample |Δω| per IMU interval h; a linear
        change over the gap Δ then integrates to an angle error |Δω|·Δ²/(2h)."""
        if self.time_s is None or self._last_dw is None or self._last_h <= 0.0:
            return 0.0
        gap = time_s - self.time_s
        if gap <= 0.0:
            return 0.0
        return (self._last_dw * gap * gap / (2.0 * self._last_h)) ** 2

    def will_step(self, dt: float) -> bool:
        """True when the next ``step`` with this dt runs the (decimated) EKF."""
        return self._acc.due(dt)

    def _attitude_now(self):
        q_then = self._buffer[0].q_raw
        q_del = self.ekf.quat()  # q(Θ) of the delayed state (cached: state_trig.py)
        if q_then is self._q_raw:
            return self.ekf.angles(), q_del
        q_now = quat_mul(q_del, quat_conj_mul(q_then, self._q_raw))
        return euler_from_quat(q_now), q_now

    def last_innovations(self) -> List[Tuple[str, Innovation]]:
        out = []
        if self.ekf.last_accel is not None:
            out.append(("accel", self.ekf.last_accel))
        if self.ekf.last_heading is not None:
            out.append(("heading", self.ekf.last_heading))
        if self.ekf.last_gravity is not None:
            out.append(("gnss_gravity", self.ekf.last_gravity))
        return out

    # --------------------------------------------------------------- helpers
    def _feed_detector_gyro(self, entry: FilterStep) -> None:
        b = self.ekf.bias
        p, q, r = entry.gyro[0] - b[0], entry.gyro[1] - b[1], entry.gyro[2] - b[2]
        gyro_norm = math.sqrt(p * p + q * q + r * r)  # eq. (21)
        self.detector.update_gyro(entry.time_s, gyro_norm, self.ekf.heading_rate(entry.gyro))

    def _fuse_headings(self) -> None:
        t = self.delayed_time_s
        while self._headings and self._headings[0][0] <= t + self.TIME_EPS:
            h_time, h, air = self._headings.popleft()
            if t - h_time > MAX_LATE_S:
                continue  # far too old for this state (after a delay jump)
            if t - h_time > self.TIME_EPS and self.config.fuse_late_at_own_time:
                h, air = self._transport_heading(h_time, h, air)
            was_init = self.ekf.heading_initialized
            if air is not None and self.ekf.n >= 8:
                self.ekf.update_air_velocity(air[:2], air[2], t)
            else:
                self.ekf.update_heading(h, t)
            if was_init:
                self.heading_updates += 1

    def _transport_heading(self, h_time: float, h: float, air):
        """A heading (or air-relative velocity) valid at ``h_time``, moved to the delayed
        clock with the filter's own gyro increment since (``late.py``): the fix is fused
        as of its own time, not of the step that happened to reach it."""
        entry = self._buffer[0]
        dpsi = heading_change(self._past, self.ekf, h_time, (entry.time_s, entry.q_raw))
        if dpsi is None:
            return h, air
        self.late_headings += 1
        if air is not None:
            wind = self.ekf.wind_ne
            wn, we = (wind[0], wind[1]) if wind is not None else (0.0, 0.0)
            c, s = math.cos(dpsi), math.sin(dpsi)
            an, ae = air[0] - wn, air[1] - we  # the air-relative part turns with ψ
            air = (wn + c * an - s * ae, we + s * an + c * ae, air[2])
        return h + dpsi, air
