"""When the models behind the cross-checks hold: vehicle type and coordinated flight.

A residual against an analytical estimator is evidence about a *sensor* only while
the estimator's model applies. Two conditions are tested here (issue 14):

* **Vehicle type** (HEARTBEAT ``type``): the fixed-wing physics of Kosacki & Tomczyk -
  coordinated turn (§2.3-2.5), flight-path angle + angle of attack (§2.2), pitch
  from the longitudinal acceleration (§2.1), heading from track and wind (§2.7),
  the wind triangle of ``airspeed~gps_wind``, and the quasi-static gravity
  estimators (a multirotor's accelerometer sees thrust, not the tilt) - applies to a
  fixed wing only. Without a HEARTBEAT from an autopilot the vehicle is assumed to
  be a fixed wing (the product's default, ArduPlane).
* **Coordinated flight**: the coordinated-turn relations tan φ = V·ψ̇/g and
  heading ≈ air-relative track assume zero sideslip, i.e. a lateral specific force
  f_y ≈ 0 ("ball centred"). A rudder failure breaks that (ALFA rudder flight:
  1 s mean |f_y| 2-4.2 m/s² after the failure, ≤ 2.0 m/s² in every clean real flight
  at hand). The model is off while |f̄_y| > ``enter_m_s2`` and on again once it has
  stayed below ``exit_m_s2`` for ``hold_s``.

Estimators that rest on coordinated flight also carry the pseudo-source
:data:`COORDINATED` in their residual signatures, so that if the gate is late, the
isolation step can name the *model* (an estimate: reported, no sensor state)
rather than a healthy sensor; those that level on the accelerometer carry
:data:`GRAVITY_REFERENCE` for the same reason.
"""

from __future__ import annotations

from typing import Optional

from .buffers import SampleBuffers

#: pseudo-source of every residual through a coordinated-flight estimator
COORDINATED = "coordinated_flight"
#: pseudo-source of every residual through an estimate that levels itself on the
#: accelerometer's gravity direction: the quasi-static gravity estimators, and the
#: companion EKF, whose roll/pitch correction does the same when its centripetal
#: compensation falls short (a 50 Hz JSBSim flight: EKF and roll_gravity both 16°
#: off the AHRS in a 15° turn, and the gyro was blamed)
GRAVITY_REFERENCE = "gravity_reference"
#: the AHRS's body rates as a source of their own in the isolation (the health
#: sensor is ``ahrs``): a rate check cannot see the attitude, and an attitude
#: check cannot see the rates (issue H3)
AHRS_RATE = "ahrs_rate"
#: such aspects -> the health sensor they belong to
ASPECT_OF = {AHRS_RATE: "ahrs"}
GRAVITY_ESTIMATORS = frozenset({"roll_gravity", "pitch_gravity"})
#: estimators whose model assumes coordinated (zero-sideslip) flight
COORDINATED_ESTIMATORS = frozenset({"roll_track_rate", "roll_yaw_rate", "roll_mag_heading_rate",
                                    "heading_gps_wind", "heading_gps_course"})
#: estimators built on fixed-wing physics (off for other vehicle types)
FIXED_WING_ESTIMATORS = COORDINATED_ESTIMATORS | {"pitch_accel", "pitch_fpa_aoa",
                                                  "roll_gravity", "pitch_gravity"}
#: MAV_TYPE values flown as a fixed wing all the time (VTOLs hover: not included)
FIXED_WING_TYPES = frozenset({1, 16})  # FIXED_WING, FLAPPING_WING
#: MAV_AUTOPILOT_INVALID: ground stations and non-flight components
_AUTOPILOT_INVALID = 8
#: MAV_TYPE of components that are not the vehicle itself (GCS, onboard
#: controller, gimbal, ADS-B, camera …)
_NOT_A_VEHICLE = frozenset({6, 18, 26, 27, 30, 31, 32, 33, 34, 36, 37, 38, 39, 40, 41, 42})


class VehicleKind:
    """The vehicle type from the autopilot's HEARTBEAT (None until one is seen)."""

    def __init__(self) -> None:
        self.mav_type: Optional[int] = None

    def observe(self, sample) -> None:
        if sample.autopilot == _AUTOPILOT_INVALID or sample.mav_type in _NOT_A_VEHICLE:
            return
        self.mav_type = int(sample.mav_type)

    @property
    def fixed_wing(self) -> bool:
        return self.mav_type is None or self.mav_type in FIXED_WING_TYPES


class CoordinatedFlight:
    """Is the flight coordinated (|mean lateral specific force| small)?"""

    def __init__(self, buffers: SampleBuffers, enter_m_s2: float = 2.5, exit_m_s2: float = 1.5,
                 hold_s: float = 3.0, window_s: float = 1.0):
        self.buf = buffers
        self.enter, self.exit, self.hold_s, self.window_s = enter_m_s2, exit_m_s2, hold_s, window_s
        self.holds = True
        self._calm_since: Optional[float] = None
        #: times the model was found not to hold (a counted, logged condition)
        self.breaks = 0
        self.lateral_m_s2: Optional[float] = None

    def update(self, now: float) -> bool:
        # the lateral components of ``window(accel_hist, now - window_s, now)``, in
        # its order (newest first), without the list of vectors
        t0 = now - self.window_s
        ys = []
        for ts, x in reversed(self.buf.accel_hist):
            if ts < t0:
                break
            if ts <= now:
                ys.append(x[1])
        if len(ys) < 2:
            return self.holds
        fy = sum(ys) / len(ys)
        self.lateral_m_s2 = fy
        if self.holds and abs(fy) > self.enter:
            self.holds = False
            self.breaks += 1
            self._calm_since = None
        elif not self.holds:
            if abs(fy) < self.exit:
                if self._calm_since is None:
                    self._calm_since = now
                if now - self._calm_since >= self.hold_s:
                    self.holds = True
            else:
                self._calm_since = None
        return self.holds
