"""Inertial cross-checks: gyro vs AHRS rates, accelerometer vs GPS, IMU vs second IMU."""

from __future__ import annotations

from typing import Optional

import numpy as np

from .buffers import SampleBuffers
from .checkbase import (CheckStatus, CrossCheck, EpochInputs, VectorResidual, finite3,
                        nearest, quadratic_coefficient, slope, window)
from .geo import G, body_from_ned
from .residuals import ResidualSpec


class GyroVsAhrsRate(CrossCheck):
    """IMU gyro − the AHRS's body rates (ATTITUDE rollspeed…), per axis; the learned
    offset is the raw vs bias-corrected gyro difference."""

    name, sources, unit = "gyro~ahrs_rate", ("gyro", "ahrs"), "rad/s"

    def __init__(self, buffers: SampleBuffers, spec: ResidualSpec):
        super().__init__()
        self.buf = buffers
        self.residual = VectorResidual(self.name, ("p", "q", "r"), spec)
        #: this epoch's residual (None when not computable), for GyroVsAhrsRateSlow
        self.last_residual = None
        self.last_time: Optional[float] = None

    def evaluate(self, now: float, epoch: EpochInputs) -> CheckStatus:
        ahrs, new_ahrs = epoch.ahrs, epoch.new_ahrs
        res = None
        if new_ahrs and ahrs.rates_rad_s is not None and self.buf.gyro_hist:
            t, w = nearest(self.buf.gyro_hist, ahrs.time_s)
            if abs(t - ahrs.time_s) <= 0.06 and finite3(ahrs.rates_rad_s):
                res = tuple(a - b for a, b in zip(w, ahrs.rates_rad_s))
        if res is None and not new_ahrs and ahrs is not None:
            return self.hold(now)
        self.last_residual, self.last_time = res, now
        st = self.residual.update(now, res, learn=epoch.suspicious.isdisjoint(self.sources))
        return self.verdict(now, st)


class GyroVsAhrsRateSlow(CrossCheck):
    """The gyro − AHRS-rate residual low-passed over ≈4 s with a 0.004 rad/s floor:
    a scale error shows only as (k − 1)·ω, 0.026 rad/s for k = 1.5 in a 15° turn at
    50 m/s (ω = g tan φ / V, Kosacki & Tomczyk eq. 11), 2.6σ of the 0.6 s check's
    0.01 rad/s floor. Averaging over 4 s lowers the clean spread to ≤ 0.004 rad/s in
    the JSBSim flights (2.5-50 Hz) and ≤ 0.021 rad/s on the real 10 Hz log (learned
    σ ≈ 0.009 there), so σ can be tighter without false alarms."""

    name, sources, unit = "gyro~ahrs_rate.slow", ("gyro", "ahrs"), "rad/s"

    def __init__(self, fast: GyroVsAhrsRate, spec: ResidualSpec):
        super().__init__()
        self.fast = fast
        self.residual = VectorResidual(self.name, ("p", "q", "r"), spec)

    def evaluate(self, now: float, epoch: EpochInputs) -> CheckStatus:
        if self.fast.last_time != now:
            return self.hold(now)
        st = self.residual.update(now, self.fast.last_residual,
                                  learn=epoch.suspicious.isdisjoint(self.sources))
        return self.verdict(now, st)


class AccelVsGps(CrossCheck):
    """Mean specific force over 1 s − C_bn·(a_GPS − g), a_GPS from the slope of GPS
    velocity and the curvature of GPS altitude (f = C_bn (a − g), g = (0, 0, +g) NED)."""

    name, sources, unit = "accel~gps", ("accel", "gps", "ahrs"), "m/s²"

    def __init__(self, buffers: SampleBuffers, spec: ResidualSpec):
        super().__init__()
        self.buf = buffers
        self.residual = VectorResidual(self.name, ("x", "y", "z"), spec)
        #: this epoch's residual rotated with the AHRS attitude at the window's
        #: centre (None when not computable), for AccelBiasVsGps
        self.centred_residual = None
        self.last_time: Optional[float] = None

    def evaluate(self, now: float, epoch: EpochInputs) -> CheckStatus:
        if not epoch.gps_new:
            return self.hold(now)
        res, self.centred_residual = self._residual(epoch)
        self.last_time = now
        st = self.residual.update(now, res, learn=epoch.suspicious.isdisjoint(self.sources))
        return self.verdict(now, st)

    def _residual(self, epoch: EpochInputs):
        """(residual with the latest attitude, residual with the window-centre one)."""
        ahrs = epoch.ahrs
        centred = None
        gps_hist = self.buf.gps_hist
        res = None
        hist = [h for h in gps_hist if h[4] is not None and gps_hist[-1][0] - h[0] <= 1.0]
        if ahrs is not None and len(hist) >= 3 and hist[-1][0] - hist[0][0] >= 0.6:
            t = np.array([h[0] for h in hist])
            a_n = slope(t, [h[4] for h in hist])
            a_e = slope(t, [h[5] for h in hist])
            f = window(self.buf.accel_hist, t[0], t[-1])
            # vertical acceleration: curvature of GPS altitude over 2 s (GPS_RAW_INT
            # has no vertical velocity), a_d = −d²h/dt²
            alt = [(h[0], h[3]) for h in gps_hist
                   if h[3] is not None and gps_hist[-1][0] - h[0] <= 2.0]
            a_d = 0.0
            if len(alt) >= 6:
                a_d = -2.0 * quadratic_coefficient([x[0] for x in alt], [x[1] for x in alt])
            if len(f) >= 3:
                f_mean = np.mean(np.array(f), axis=0)
                a_ned = (a_n, a_e, a_d - G)
                exp = body_from_ned(ahrs.roll_rad, ahrs.pitch_rad, ahrs.yaw_rad, a_ned)
                res = tuple(float(f_mean[i] - exp[i]) for i in range(3))
                # the latest attitude lags the window means by half a window: in a
                # 45° turn that rotates ~1 m/s² into the residual (clean JSBSim
                # flights); the slow check uses the attitude at the window's centre
                mid = nearest(self.buf.ahrs_hist, 0.5 * (t[0] + t[-1]))
                if mid is not None and abs(mid[0] - 0.5 * (t[0] + t[-1])) <= 0.3:
                    exp_c = body_from_ned(*mid[1], a_ned)
                    centred = tuple(float(f_mean[i] - exp_c[i]) for i in range(3))
        return res, centred


class AccelBiasVsGps(CrossCheck):
    """The ``accel~gps`` residual averaged over several seconds (``filter_tau_s``
    4 s): turbulence and GPS-velocity noise average out, a bias does not, so a
    2 m/s² accelerometer bias - below 5σ of the 1 s check - is seen (issue 14)."""

    name, sources, unit = "accel~gps.slow", ("accel", "gps", "ahrs"), "m/s²"

    def __init__(self, fast: AccelVsGps, spec: ResidualSpec):
        super().__init__()
        self.fast = fast
        self.residual = VectorResidual(self.name, ("x", "y", "z"), spec)

    def evaluate(self, now: float, epoch: EpochInputs) -> CheckStatus:
        if self.fast.last_time != now:
            return self.hold(now)
        st = self.residual.update(now, self.fast.centred_residual,
                                  learn=epoch.suspicious.isdisjoint(self.sources))
        return self.verdict(now, st)


class ImuPairHalf(CrossCheck):
    """Primary − second IMU, accelerometer or gyro half (where the autopilot sends
    two IMUs). The halves are separate sources: a gyro-only fault in the second IMU
    must not be exonerated by its healthy accelerometer."""

    def __init__(self, buffers: SampleBuffers, part: str, spec: ResidualSpec):
        super().__init__()
        self.buf = buffers
        self.part = part  # "accel" or "gyro"
        self.name = f"imu0~imu1.{part}"
        self.sources = (part, f"imu1_{part}")
        self.unit = "m/s²" if part == "accel" else "rad/s"
        self.residual = VectorResidual(self.name, ("x", "y", "z"), spec)

    def evaluate(self, now: float, epoch: EpochInputs) -> Optional[CheckStatus]:
        b = self.buf.imu1
        if b is None:
            return None  # no second IMU on this vehicle: the check does not exist
        res = None
        if now - b.time_s <= 0.5 and self.buf.accel_hist and self.buf.gyro_hist:
            if self.part == "accel":
                hist, other = self.buf.accel_hist, b.specific_force_m_s2
            else:
                hist, other = self.buf.gyro_hist, b.gyro_rad_s
            t, mine = nearest(hist, b.time_s)
            if abs(t - b.time_s) <= 0.03 and finite3(other):
                res = tuple(x - y for x, y in zip(mine, other))
        st = self.residual.update(now, res, learn=epoch.suspicious.isdisjoint(self.sources))
        return self.verdict(now, st)

