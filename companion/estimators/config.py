"""Config section ``[estimators]``: provider orders and validity thresholds."""

from __future__ import annotations

import dataclasses

from dataclasses import dataclass
from typing import Tuple

from ..config import register_section


#: provider names each quantity may list (``ahrs``/``gps`` = the hardware source)
PROVIDERS = {
    "roll": ("ahrs", "ekf", "roll_track_rate", "roll_yaw_rate", "roll_mag_heading_rate", "roll_gravity"),
    "pitch": ("ahrs", "ekf", "pitch_accel", "pitch_fpa_aoa", "pitch_gravity"),
    "heading": ("ahrs", "heading_gps_wind", "ekf", "heading_mag", "heading_gps_course"),
    "track": ("gps", "track_wind"),
    "groundspeed": ("gps", "groundspeed_wind"),
}


@dataclass(frozen=True)
class EstimatorsConfig:
    """Section ``[estimators]``: provider order per quantity and validity thresholds."""

    # --- frontend: ordered providers per quantity (default order: Kosacki & Tomczyk Table 1,
    # best accuracy first, hardware AHRS / GPS first while healthy). "ekf" is the
    # independent attitude EKF (companion.ekf): Kosacki & Tomczyk Fig. 1 "version B", a
    # second attitude module ahead of the analytical estimates; for heading it
    # follows §2.7, which is better while GPS and wind are good ---------------
    roll_providers: Tuple[str, ...] = ("ahrs", "ekf", "roll_track_rate", "roll_yaw_rate",
                                       "roll_mag_heading_rate", "roll_gravity")
    pitch_providers: Tuple[str, ...] = ("ahrs", "ekf", "pitch_accel", "pitch_fpa_aoa",
                                        "pitch_gravity")
    heading_providers: Tuple[str, ...] = ("ahrs", "heading_gps_wind", "ekf", "heading_mag",
                                          "heading_gps_course")
    track_providers: Tuple[str, ...] = ("gps", "track_wind")
    groundspeed_providers: Tuple[str, ...] = ("gps", "groundspeed_wind")
    #: a provider higher in the list must be valid this long before we switch back up
    switch_up_hold_s: float = 1.0
    #: voting (paper 000 Fig. 1, extended to the providers): a provider that
    #: disagrees by more than vote_k·√(σa²+σb²) with two others that agree is voted
    #: out after vote_hold_s, readmitted after agreeing again for vote_readmit_s
    #: (0 = no voting)
    vote_k: float = 3.0
    vote_hold_s: float = 0.5
    vote_readmit_s: float = 2.0
    #: providers that are one measurement (selector.SAME_SOURCE: §2.7 and the GNSS
    #: course, both the GNSS velocity's direction) vote a system out of that quantity only
    #: (the EKF keeps its roll and pitch when only they outvote its heading)
    vote_same_source_once: bool = True
    #: blend the agreeing providers by inverse variance instead of picking one
    blend: bool = True
    #: the provider the blend is built around: "sigma" (lowest calibrated σ: better
    #: on the real 2.5 Hz flights) or "order" (first valid in the lists above: better
    #: for heading on the simulated pattern, where the EKF heading σ is optimistic)
    blend_base: str = "sigma"
    #: quantities in which a valid EKF is blended with the analytical providers; in
    #: the others it is the output as is (docs/estimators.md)
    blend_ekf_quantities: Tuple[str, ...] = ("roll", "pitch", "heading")
    #: providers whose errors are not independent of a valid EKF's: never blended
    #: with it. roll_track_rate and pitch_accel read the GNSS-velocity derivative
    #: the EKF fuses itself (gravity aiding); roll_yaw_rate the same gyro, and it
    #: shares §2.4's coordinated-turn model error; roll_gravity/pitch_gravity level
    #: the same specific force the EKF's gravity measurement uses; heading_gps_course
    #: is the GNSS velocity direction the EKF's heading measurement is built from
    #: (eq. 18 or, with the circle-fit wind, §2.7), so its crab angle is all it adds
    ekf_correlated_providers: Tuple[str, ...] = ("roll_track_rate", "pitch_accel", "roll_yaw_rate",
                                                 "roll_gravity", "pitch_gravity", "heading_gps_course")
    #: while a provider whose σ has been checked against the AHRS (sigma_calibrate,
    #: sigma_cal_min_learn_s) is valid, leave the unchecked ones out of the blend: their
    #: weight would rest on a model σ nobody verified (selector._checked)
    blend_checked_only: bool = True
    #: blend the EKF's heading from the circle-fit wind and heading_gps_wind by their
    #: winds' σ alone: both are atan2(v_GPS − wind), the rest of their error is common
    #: (selector._common_error_weights)
    heading_blend_by_wind_sigma: bool = True
    #: check those two own σ against the two headings' difference (no AHRS needed,
    #: so it keeps working after the loss), forgetting over this memory, s; raises both
    #: own σ by √E[z²] (sigma_scale.OwnSigmaCheck); 0 = off
    heading_own_sigma_check_s: float = 30.0
    #: GNSS-velocity headings (§2.7, GNSS course) and the wind learned without airspeed
    #: take the air velocity in the body x-z plane (no sideslip) with the roll/pitch,
    #: not along the heading: in a banked turn it points atan(tanΦ·sinΘ) off the nose
    #: (companion/sideslip.py). Off by default: right for coordinated turns (the
    #: simulator's, bench_alfa_like), but on the real alfa_2hz flights it made §2.7's
    #: heading worse on 9 of 10 (their turns are not coordinated; docs/estimators.md)
    heading_zero_sideslip: bool = False
    #: scale each provider's σ by its normalised error against the trusted AHRS
    #: (learned in flight, frozen when the AHRS is lost; estimators/sigma_scale.py)
    sigma_calibrate: bool = True
    sigma_cal_memory_s: float = 60.0
    sigma_cal_min_learn_s: float = 10.0
    #: quantities blended by the generalised least-squares mean with each provider
    #: pair's error correlation learned against the trusted AHRS (same memory, frozen
    #: at the loss; estimators/error_correlation.py): a provider whose errors follow a
    #: better one's gets less weight, none once ρ ≥ σ_better/σ_it; () = off. Heading
    #: is not in the default: with it the 10 Hz log family gets better (heading ratio
    #: 1.03-1.04 → 0.98-1.0) but bench_robust's no-GLOBAL_POSITION_INT case worse
    #: (9.0 → 10.4°; docs/estimators.md, branch heading19). If listed, the EKF's heading
    #: pairs learn only once its yaw is converged (built from the air velocity,
    #: ``heading_correlation_after_convergence``): before, it still converges from the
    #: GNSS course, a correlation that does not hold after the loss
    blend_correlation_quantities: Tuple[str, ...] = ("roll", "pitch")
    heading_correlation_after_convergence: bool = True

    # --- freshness ------------------------------------------------------------
    #: the autopilot's attitude counts as present for this long after a sample
    ahrs_max_age_s: float = 0.6
    #: assumed 1-σ error of the autopilot's roll/pitch (heading: twice this)
    ahrs_sigma_rad: float = 0.01
    #: propagate the last AHRS attitude with the gyro (eq. 1) between its samples
    ahrs_gyro_propagation: bool = True
    imu_max_age_s: float = 0.5
    #: use the pre-filter's output (cache.filtered_imu) when it exists
    use_prefiltered_imu: bool = True
    #: low-pass of the raw IMU while no pre-filtered IMU exists (0 = raw samples)
    imu_lowpass_tau_s: float = 0.2
    gps_max_age_s: float = 1.0
    air_max_age_s: float = 1.0
    mag_max_age_s: float = 1.0

    # --- derivatives (local regression over sample timestamps) ----------------
    #: dTAS/dt and dH/dt window and polynomial order (1: line, 2: parabola)
    derivative_window_s: float = 2.0
    derivative_order: int = 2
    #: dΨ/dt (GPS track, magnetic heading) window and order
    rate_window_s: float = 1.5
    rate_order: int = 2
    #: dΨ_M/dt (magnetometer heading, §2.5) window and order
    mag_rate_window_s: float = 1.5
    mag_rate_order: int = 1

    #: §2.1's dV/dt: "gps_then_tas" = inertial along-heading acceleration from the
    #: GPS velocity when GPS is usable, else dTAS/dt; "tas" = the paper's dTAS/dt only
    pitch_accel_speed_rate: str = "gps_then_tas"
    #: window and order of the GPS-velocity derivative used for that
    gps_accel_window_s: float = 1.5
    gps_accel_order: int = 2

    #: §2.3's speed: "tas_then_gps" (derived: the yaw rate turns the air velocity)
    #: or "gps" (the paper's V_GS)
    roll_yaw_rate_speed: str = "tas_then_gps"

    # --- validity -------------------------------------------------------------
    min_tas_m_s: float = 6.0
    min_groundspeed_m_s: float = 4.0
    #: roll estimators assume a steady turn: none while |p| is above this
    max_roll_rate_rad_s: float = 0.7
    #: §2.1 assumes quasi-steady flight: none while |ω| is above this
    max_body_rate_rad_s: float = 0.7
    #: gravity-direction companions: only when |f| is within this of g …
    gravity_max_accel_dev_m_s2: float = 0.4
    #: … and the body rates are below this (not turning)
    gravity_max_rate_rad_s: float = 0.06

    # --- §2.2 parameter learning ---------------------------------------------
    #: time constant of the recursive (exponentially forgetting) least squares
    fpa_aoa_memory_s: float = 120.0
    #: learning time before §2.2 gives estimates
    fpa_aoa_min_learn_s: float = 5.0
    #: learn an AoA offset α0 besides B (α = α0 + B·a_z/(g V_I² cosγ)); paper: False
    fpa_aoa_offset: bool = True

    # --- §2.6 / §2.7 wind learning --------------------------------------------
    wind_tau_s: float = 30.0
    #: without a TAS, learn the wind from the GPS velocity across the trusted AHRS
    #: heading (n·v = n·U, wind.CrossTrackWind), so §2.7 works on logs without air data
    wind_without_airspeed: bool = True
    #: growth of the learned wind's σ while it is frozen, m/s per √s (0 = none); 0.2
    #: makes heading_gps_wind's σ honest on the real logs after an AHRS loss (68 / 93 %
    #: of errors within 1σ / 2σ; 0.1: 57 / 87 %, 0: 48 / 79 %)
    wind_drift_m_s: float = 0.2
    wind_min_learn_s: float = 5.0

    # --- §2.5 / magnetic heading ----------------------------------------------
    #: learn the magnetic declination (+ installation offset) against the AHRS
    mag_learn_declination: bool = True
    mag_declination_tau_s: float = 30.0
    #: learn the hard-iron offset and Earth field against the trusted AHRS
    mag_calibrate: bool = True
    mag_cal_memory_s: float = 600.0
    mag_cal_min_learn_s: float = 20.0
    #: low-pass time constant of an analytical roll/pitch used to level the mag
    mag_level_tau_s: float = 1.0

    # --- uncertainty model ----------------------------------------------------
    accel_noise_m_s2: float = 0.15
    gyro_noise_rad_s: float = 0.005
    #: model-error floor added to every estimator's propagated uncertainty
    model_sigma_rad: float = 0.01

    def __post_init__(self) -> None:
        # windows and time constants divide or size buffers: they must be positive
        for key in (f.name for f in dataclasses.fields(self)):
            if key.endswith(("_window_s", "_tau_s", "_memory_s")) and not getattr(self, key) > 0.0:
                raise ValueError(f"{key}: expected a positive number of seconds, got {getattr(self, key)!r}")
        for quantity, known in PROVIDERS.items():
            for name in getattr(self, f"{quantity}_providers"):
                if name not in known:
                    raise ValueError(f"{quantity}_providers: unknown provider {name!r} "
                                     f"(known: {', '.join(known)})")
        if not 0.0 <= self.wind_drift_m_s <= 10.0:
            raise ValueError(f"wind_drift_m_s: expected 0-10 m/s per √s, got {self.wind_drift_m_s!r}")
        if not 0.0 <= self.heading_own_sigma_check_s <= 3600.0:
            raise ValueError("heading_own_sigma_check_s: expected 0 (off) to 3600 s, "
                             f"got {self.heading_own_sigma_check_s!r}")
        if self.pitch_accel_speed_rate not in ("gps_then_tas", "tas"):
            raise ValueError("pitch_accel_speed_rate: expected 'gps_then_tas' or 'tas'")
        if self.blend_base not in ("order", "sigma"):
            raise ValueError("blend_base: expected 'order' or 'sigma'")
        for key in ("blend_ekf_quantities", "blend_correlation_quantities"):
            for name in getattr(self, key):
                if name not in ("roll", "pitch", "heading"):
                    raise ValueError(f"{key}: unknown quantity {name!r} "
                                     "(known: roll, pitch, heading)")
        if self.roll_yaw_rate_speed not in ("tas_then_gps", "gps"):
            raise ValueError("roll_yaw_rate_speed: expected 'tas_then_gps' or 'gps'")
        for key in ("derivative_order", "rate_order", "mag_rate_order", "gps_accel_order"):
            if getattr(self, key) not in (1, 2):
                raise ValueError(f"{key}: expected 1 or 2")


register_section("estimators", EstimatorsConfig, order=30)
