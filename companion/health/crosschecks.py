"""Cross-checks between redundant sources: each one a residual with its own σ.

Every check names the *sources* its residual depends on (health sensors, plus
``ekf`` / estimator names / ``imu1`` which have no health state of their own); the
isolation step (``voting.py``) uses exactly these signatures. Each check is one
small class with the shared ``evaluate(now, epoch) -> CheckStatus`` shape
(``checkbase.py``; ``checks_inertial.py``, ``checks_air.py``, ``checks_gps.py``,
``attitude_vote.py``); this module only holds their specs and runs them in order.
Checks read the sample buffers (not ``frame.usable``), so a failed sensor keeps being judged and can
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
baro~gps_climb         dH_baro/dt − GPS climb rate over 3 s windows (baro, gps)
mag~gps_heading        tilt-compensated magnetic heading − air-relative GPS course
                       atan2(v_E − w_E, v_N − w_N) (Kosacki & Tomczyk §2.7), learned
                       declination offset (mag, gps, ahrs)
gps_jump               GPS position − dead reckoning from the previous fix with the
                       Doppler velocity (gps); a hard finding
gps_pos~vel            position rate over 2 s − mean Doppler velocity (gps)
ahrs~ekf, ahrs~<est>   attitude voting: AHRS vs companion EKF vs each analytical
ekf~<est>              estimator, per axis (ahrs / ekf + its inputs / estimator's
                       sensors); architectures A/B/C of Kosacki & Tomczyk Figure 1
=====================  ==========================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, Iterable, List, Mapping, Optional, Tuple

from ..samples import (AirDataSample, AttitudeSample, GpsSample, ImuSample, MagSample, Sample,
                       VehicleSample)
from .attitude_vote import AXES, AttitudeVote, axis_of
from .buffers import SampleBuffers
from .checkbase import CheckStatus, CrossCheck, EpochInputs
from .checks_air import (AirspeedVsGpsWind, BaroVsGpsAltitude, BaroVsGpsClimb, LearnedWind,
                         MagVsEarthField, MagVsGpsHeading)
from .checks_gps import GpsJump, GpsPosVsVel
from .checks_mag import MagVsAhrsRotation
from .checks_gyro_scale import GyroScaleVsAhrsRate
from .checks_inertial import (AccelBiasVsGps, AccelVsGps, GyroVsAhrsRate,
                              GyroVsAhrsRateSlow, ImuPairHalf)
from .models import COORDINATED, GRAVITY_REFERENCE, CoordinatedFlight, VehicleKind
from .residuals import ResidualSpec

__all__ = ["CheckStatus", "CrossCheckSpecs", "CrossChecks", "attitude_estimators"]


def attitude_estimators(estimator_sensors: Mapping[str, Tuple[str, ...]]) -> Dict[str, Tuple[str, ...]]:
    """The estimators that give a roll, pitch or heading (the attitude voters), from
    the pipeline's ``{estimator: sensors}`` map."""
    return {name: tuple(sensors) for name, sensors in estimator_sensors.items()
            if axis_of(name) in AXES}


@dataclass(frozen=True)
class CrossCheckSpecs:
    """Residual specs per check family (units in each check's residual unit)."""

    #: raw gyro vs bias-corrected AHRS rates: the offset (gyro bias) is learned in
    #: warm-up, then only very slowly, so a bias step is not absorbed
    gyro: ResidualSpec = ResidualSpec(sigma_floor=0.01, learn_offset=True, filter_tau_s=0.6,
                                      offset_tau_s=900.0)
    #: the same residual averaged over ~4 s (gyro scale error in gentle turns)
    gyro_slow: ResidualSpec = ResidualSpec(sigma_floor=0.004, learn_offset=True, filter_tau_s=4.0,
                                           offset_tau_s=900.0)
    gyro_slow_check: bool = True
    #: the slope of the same residual on the AHRS rate (gyro scale, checks_inertial.py)
    gyro_scale: ResidualSpec = ResidualSpec(sigma_floor=0.08, learn_offset=True, filter_tau_s=0.5,
                                            offset_tau_s=900.0, warmup_s=5.0)
    gyro_scale_check: bool = True
    accel: ResidualSpec = ResidualSpec(sigma_floor=0.8, filter_tau_s=1.0)
    #: the same residual averaged over ~4 s (accelerometer bias)
    accel_slow: ResidualSpec = ResidualSpec(sigma_floor=0.3, filter_tau_s=4.0)
    accel_slow_check: bool = True
    imu_pair: ResidualSpec = ResidualSpec(sigma_floor=0.05, learn_offset=True)
    #: the wind triangle misses wind shear in climbs and lags the learned wind: a
    #: 0.7 m/s floor gave 7 false alarms per clean hour in the JSBSim flights
    airspeed: ResidualSpec = ResidualSpec(sigma_floor=1.0, filter_tau_s=1.0, sigma_up_tau_s=60.0)
    #: pressure altitude vs geometric altitude differ by T/T_ISA (a few % of height
    #: changes), so the datum offset is re-learned within about a minute
    baro_alt: ResidualSpec = ResidualSpec(sigma_floor=1.5, learn_offset=True, filter_tau_s=1.0,
                                          offset_tau_s=40.0)
    #: baro vs GPS climb over 3 s windows, low-passed over 2 s: clean |r̄| ≤ 0.43 m/s
    #: (≤ 2.9 × the 0.15 m/s floor) on the real 10 Hz log and the JSBSim flights at
    #: 2.5/10/50 Hz, a 1 m/s baro drift is 6.7σ (2 s windows, 0.5 s, 0.3 m/s: 3.3σ).
    #: σ decays over 60 s (300 s kept the take-off's σ, ~0.21 m/s, for minutes);
    #: it still rises over 300 s only, so a drift cannot grow its own σ
    baro_climb: ResidualSpec = ResidualSpec(sigma_floor=0.15, filter_tau_s=2.0, sigma_tau_s=60.0)
    baro_climb_window_s: float = 3.0
    mag: ResidualSpec = ResidualSpec(sigma_floor=math.radians(4.0), learn_offset=True,
                                     wrap_angle=True, filter_tau_s=1.0)
    gps_vel: ResidualSpec = ResidualSpec(sigma_floor=0.3, filter_tau_s=1.0)
    #: compass field vs the learned Earth field (G): σ never below 1.5 µT; the
    #: Earth field (offset) learned in warm-up, then over 900 s
    mag_field: ResidualSpec = ResidualSpec(sigma_floor=0.015, learn_offset=True, filter_tau_s=1.0,
                                           offset_tau_s=900.0, offset_from_first=True)
    mag_earth_field: bool = True
    #: compass field change − the change the AHRS rates explain (checks_mag.py),
    #: high-passed over mag_rotation_tau_s: a disturbance ⟂ the Earth field
    mag_rotation: ResidualSpec = ResidualSpec(sigma_floor=0.015, filter_tau_s=1.0)
    mag_rotation_tau_s: float = 5.0
    mag_rotation_check: bool = True
    #: analytical estimators are quasi-static approximations (Kosacki & Tomczyk Table 1:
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
    """Runs every cross-check in a fixed order over shared sample buffers."""

    def __init__(self, specs: CrossCheckSpecs = CrossCheckSpecs(),
                 estimator_sensors: Mapping[str, Tuple[str, ...]] = None):
        self.specs = s = specs
        self.buffers = buf = SampleBuffers()
        self.wind = LearnedWind(s.wind_tau_s)
        self.gps_jump = GpsJump(s.jump_k, s.jump_min_m, s.jump_hold_s)
        accel = AccelVsGps(buf, s.accel)
        gyro = GyroVsAhrsRate(buf, s.gyro)
        checks: List[CrossCheck] = [
            gyro, accel,
            ImuPairHalf(buf, "accel", s.imu_pair),
            ImuPairHalf(buf, "gyro", ResidualSpec(sigma_floor=0.01, learn_offset=True)),
            AirspeedVsGpsWind(buf, s.airspeed, self.wind, s.min_flight_speed_m_s),
            BaroVsGpsAltitude(buf, s.baro_alt), BaroVsGpsClimb(buf, s.baro_climb,
                                                                    s.baro_climb_window_s)]
        if s.mag_gps_heading:
            checks.append(MagVsGpsHeading(buf, s.mag, self.wind, s.min_flight_speed_m_s,
                                          s.mag_max_roll_rad))
        if s.gyro_slow_check:
            checks.append(GyroVsAhrsRateSlow(gyro, s.gyro_slow))
        if s.gyro_scale_check:
            checks.append(GyroScaleVsAhrsRate(gyro, s.gyro_scale))
        if s.accel_slow_check:
            checks.append(AccelBiasVsGps(accel, s.accel_slow))
        if s.mag_earth_field:
            checks.append(MagVsEarthField(buf, s.mag_field))
        if s.mag_rotation_check:
            checks.append(MagVsAhrsRotation(buf, s.mag_rotation, s.mag_rotation_tau_s))
        checks += [self.gps_jump, GpsPosVsVel(buf, s.gps_vel)]
        self.checks = checks
        #: every single-status check by its name (``gps_jump``, ``baro~gps_alt`` …)
        self.by_name: Dict[str, CrossCheck] = {c.name: c for c in checks}
        #: check name -> its sources as the isolation sees them, where they differ
        self.isolation_sources: Dict[str, Tuple[str, ...]] = {
            c.name: c.isolation_sources for c in checks if c.isolation_sources is not None}
        #: check name -> the sources its quiet verdict does not vouch for
        self.weak: Dict[str, Tuple[str, ...]] = {c.name: c.weak_for for c in checks if c.weak_for}
        self.attitude = AttitudeVote(s.attitude, attitude_estimators(estimator_sensors or {}))
        self.vehicle = VehicleKind()
        self.coordinated = CoordinatedFlight(buf)
        self._last_ahrs_t: Optional[float] = None
        self._last_gps_t: Optional[float] = None

    @property
    def estimator_sensors(self) -> Dict[str, Tuple[str, ...]]:
        """The attitude estimators voted on and the sensors each reads."""
        return self.attitude.estimator_sensors

    @property
    def estimate_sources(self) -> frozenset:
        """Sources that are analytical estimates or models, not hardware."""
        return frozenset({"ekf", COORDINATED, GRAVITY_REFERENCE} | set(self.estimator_sensors))

    @property
    def innovation(self) -> Optional[Tuple[float, float]]:
        """The latest GPS dead-reckoning innovation (n, e), m."""
        return self.gps_jump.innovation

    @property
    def wind_ne(self) -> Optional[List[float]]:
        return self.wind.ne

    # ------------------------------------------------------------------ samples
    def observe(self, sample: Sample, primary_imu: Optional[int],
                mag_instance: Optional[int] = 0) -> None:
        if isinstance(sample, ImuSample):
            self.buffers.add_imu(sample, primary_imu)
        elif isinstance(sample, GpsSample):
            self.observe_gps(sample)
        elif isinstance(sample, AirDataSample):
            self.buffers.add_air(sample)
        elif isinstance(sample, MagSample):
            self.buffers.add_mag(sample, mag_instance)
        elif isinstance(sample, AttitudeSample):
            self.buffers.add_ahrs(sample)
        elif isinstance(sample, VehicleSample):
            self.vehicle.observe(sample)

    def observe_gps(self, sample: GpsSample) -> None:
        """A GPS sample (``observe`` for a caller that already knows the type)."""
        added = self.buffers.add_gps(sample)
        if added is not None:
            self.gps_jump.on_fix(*added)

    # ------------------------------------------------------------------ epoch
    def evaluate(self, now: float, cache, values: Mapping[str, Optional[float]],
                 diagnostics: Mapping[str, object], suspicious: Iterable[str]) -> Dict[str, CheckStatus]:
        """All checks at epoch time ``now``. ``suspicious``: sources whose learning
        must freeze (not OK)."""
        ahrs = cache.ahrs if cache.ahrs is not None and now - cache.ahrs.time_s <= 1.0 else None
        new_ahrs = ahrs is not None and ahrs.time_s != self._last_ahrs_t
        if ahrs is not None:
            self._last_ahrs_t = ahrs.time_s
        gps_hist = self.buffers.gps_hist
        gps_new = bool(gps_hist) and gps_hist[-1][0] != self._last_gps_t
        if gps_hist:
            self._last_gps_t = gps_hist[-1][0]
        epoch = EpochInputs(ahrs, new_ahrs, gps_new, frozenset(suspicious), values, diagnostics,
                            self.vehicle.fixed_wing, self.coordinated.update(now))
        out: Dict[str, CheckStatus] = {}
        for check in self.checks:
            status = check.evaluate(now, epoch)
            if status is not None:
                out[status.name] = status
        out.update(self.attitude.evaluate(now, epoch))
        return out
