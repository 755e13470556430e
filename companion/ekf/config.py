"""Configuration section ``[ekf]``: defaults are the thesis tuning (Appendix A.2).

Appendix A.2 lists standard deviations without a time base ("Q = diag[0.1°, …,
1·10⁻⁶/s]"). We read the process-noise values as continuous-time noise densities
per √s, i.e. ``Q_k = diag(σ²)·T``: that keeps the tuning independent of the IMU
rate, which here varies from 10 to 250 Hz. (Read as per-sample values at the
thesis's 200 Hz IMU they would be √200 ≈ 14× larger in σ.) Measurement values are
per-measurement standard deviations: 50 mg on each accelerometer axis, 10° on the
GNSS heading. A.2 gives no GNSS-position noise; the fix's own reported accuracy is
used, with the defaults below when the receiver reports none.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..config import register_section


@dataclass(frozen=True)
class EkfConfig:
    """Section ``[ekf]``: the independent AHRS's noise, gating and dynamics-detection settings
    (Alam thesis ch. 5, App. A.2)."""
    #: run the independent AHRS at all
    enabled: bool = True

    # --- attitude estimator (eq. 15-17), Appendix A.2 ---
    #: process noise on each Euler angle, deg/√s (A.2: 0.1°)
    att_q_angle_deg: float = 0.1
    #: process noise on each gyro bias, rad/s/√s (A.2: 1e-6 /s)
    att_q_bias_rad_s: float = 1e-6
    #: accelerometer measurement noise per axis, milli-g (A.2: 50 mg)
    att_r_accel_mg: float = 50.0
    #: GNSS-velocity heading measurement noise, deg (A.2: 10°)
    att_r_heading_deg: float = 10.0
    #: initial roll/pitch uncertainty after levelling on the accelerometer, deg
    att_p0_angle_deg: float = 5.0
    #: initial gyro-bias uncertainty, deg/s
    att_p0_bias_deg_s: float = 1.0
    #: GNSS heading is used only above this horizontal ground speed (eq. 19)
    heading_min_speed_m_s: float = 3.0
    #: wind (north, east) as two more states of this filter; while a true airspeed
    #: is known the GNSS measurement is the ground velocity V_h·[cos ψ, sin ψ] + w
    #: (the air-relative form of eq. 18, no crab-angle bias). Off by default = eq. (18)
    #: as printed: heading RMS improves on every flight measured (real log 6.2 → 5.3°,
    #: JSBSim 7.8 → 2.6° and 4.6 → 4.1°) but the JSBSim pattern's roll/pitch get
    #: worse (1.08/0.93 → 1.26/1.06°); see docs/ekf.md
    att_wind_states: bool = False
    #: along-track noise of that measurement (TAS error, gusts), m/s; across the track
    #: it is V_h times att_r_heading_deg, i.e. the A.2 heading noise
    att_r_airspeed_m_s: float = 1.5
    #: wind random walk, m/s/√s, and its initial uncertainty, m/s
    att_q_wind_m_s: float = 0.01
    att_p0_wind_m_s: float = 10.0
    #: the velocity may correct ψ and b_gz only once the wind's 1-σ is below this, m/s
    att_wind_release_m_s: float = 0.5
    #: without wind states: learn the wind from the GNSS ground velocity alone (the
    #: circle ‖v − w‖ = V_a over turns, companion/ekf/wind_circle.py, issue 13) and,
    #: once both axes are known, take the heading of the air-relative velocity
    #: ψ = atan2(v_E − w_E, v_N − w_N) (paper 000 §2.7) instead of the course (eq. 18,
    #: off by the crab angle). Off = eq. (18) as printed.
    att_wind_circle: bool = True
    #: air-speed scatter about its slow mean (noise of the circle fit), m/s
    att_wind_circle_r_m_s: float = 1.0
    #: wind random walk, m/s/√s, and air-speed random walk, m/s/√s, of that fit
    att_wind_circle_q_wind_m_s: float = 0.05
    att_wind_circle_q_airspeed_m_s: float = 0.3
    #: the fitted wind is used once the 1-σ of its worst-known axis is below this, m/s
    att_wind_circle_release_m_s: float = 0.7
    #: aid roll/pitch (and yaw) with the GNSS velocity increment and the specific
    #: force integrated over the same interval (companion/ekf/gnss_gravity.py, issue
    #: 13): the gravity direction in any manoeuvre, no airspeed needed. Off = the
    #: thesis's accelerometer aiding only while the dynamics detector allows it.
    att_gnss_gravity: bool = True
    #: let that measurement correct ψ, b_gz and the course bias too (in a turn the
    #: horizontal acceleration makes yaw observable, free of the crab angle). With the
    #: course bias as a state (below) ψ's variance is honest, so the update splits a
    #: turn's innovation between tilt and ψ by it (docs/ekf.md "Course bias", issue 13).
    #: On by default since issue 13's fourth pass, with the crab state and gnss_nav_lag
    #: (alone it makes the real 10 Hz tlog's heading worse: GPS_RAW_INT stamped 0.16 s
    #: late, virtual 4.5 → 7.3°); off with the other three keys = the six-state filter
    #: taking the course for the heading (examples/ekf-course-as-heading.toml)
    att_gnss_gravity_aids_yaw: bool = True
    #: keep the eq. (17) accelerometer update while GNSS-gravity updates are fresh
    #: (< 1 s); off: the detector-gated accelerometer aids only without them
    accel_aiding_with_gnss_gravity: bool = False
    #: its accelerometer share (bias, scale, integration noise), m/s², body frame
    att_gnss_gravity_r_accel_m_s2: float = 0.15
    #: 1-σ of the yaw error the filter does not estimate (crab angle / course lag of
    #: eq. 18), entered as a Schmidt consider term in that measurement's noise along
    #: the direction a yaw error moves it (gnss_gravity.gravity_yaw_consider; in a
    #: turn a yaw error otherwise becomes a pitch error ≈ δψ·tan φ); 0 = off, deg.
    #: 2.5 with the crab state (c carries most of that error; 5: heading over 1.1 of the
    #: best provider on 5 of 13 real logs, docs/ekf.md); 5 was the default without it
    att_gnss_gravity_yaw_consider_deg: float = 2.5
    #: correlation time of that error (≈ one turn): the per-update variance is
    #: σ²·T/Δt, the information N = T/Δt updates of one shared error carry, s
    att_gnss_gravity_yaw_consider_time_s: float = 20.0
    #: the course's bias against the heading (crab angle, eq. 18) as state 6 of the
    #: attitude filter: the heading measurement is ψ + c (without wind states). Use
    #: with att_gnss_gravity_aids_yaw (alone, c is unobservable and drifts). On by
    #: default (docs/ekf.md "Course bias" and "The course-bias keys as the default")
    att_course_bias_state: bool = True
    #: its initial 1-σ, deg, its random walk, deg/√s, and its change per turn: the
    #: crab asin(w_⊥/V) turns with ψ, variance σ_k² per radian of heading change
    #: (σ_k ≈ |w|/V: rad per √rad)
    att_course_bias_p0_deg: float = 5.0
    att_course_bias_q_deg: float = 0.05
    att_course_bias_per_turn: float = 0.1
    #: GNSS velocity noise per axis when the fix reports no speed accuracy, m/s
    gnss_r_vel_m_s: float = 0.15
    #: where the receiver gives no vertical velocity (GPS_RAW_INT) Δv_D is taken as
    #: 0 with this noise on w_D, m/s²
    att_gnss_gravity_r_vertical_m_s2: float = 1.5
    #: updates with a normalised innovation above this are rejected (χ²₃, 0.999)
    att_gnss_gravity_gate_nis: float = 16.3
    #: the same gate on the accelerometer's gravity direction (eq. 17; 0 = none):
    #: eq. 17 takes f ≈ −g, so a direction that far off is a manoeuvre the detector
    #: let through (issue H4: 5 s into a GNSS outage, a 29° bank with its turn rate
    #: briefly under 5°/s read as 2-10°, and the EKF levelled to 10° in 0.2 s).
    #: χ²₂(0.999), not χ²₃: the innovation of a unit vector lies in its tangent plane
    #: to first order (H's columns are ⟂ h; the radial part 1 − cos δ is second
    #: order), so its NIS has 2 degrees of freedom (16.3 was a 0.9997 gate; no
    #: figure of bench_rates --only real or the px4_highrate outages moved)
    att_accel_gate_nis: float = 13.8
    #: a run of eq. 17 rejections this long (s) and with at least this many updates
    #: inflates the roll/pitch variance by att_p0_angle_deg² (0 s = never): the gate's
    #: way back when the state is off (accel_gravity.py)
    att_accel_gate_timeout_s: float = 10.0
    att_accel_gate_timeout_count: int = 50
    #: ... counting only rejections while the gyro's heading rate (eq. 22) is under
    #: this, deg/s: in a turn the accelerometer is the one off, not the state
    att_accel_gate_timeout_max_turn_deg_s: float = 2.0
    #: before the first steady window, start from the GNSS gravity direction and the
    #: ground velocity (TRIAD, within a second of IMU + GNSS) rather than wait
    init_from_gnss: bool = True
    #: 1-σ given to that start's yaw (sideslip/crab between body x and the track), deg
    init_gnss_yaw_sigma_deg: float = 15.0
    #: the GNSS course differs from the heading by the crab angle, a slowly varying
    #: bias the filter does not estimate (eq. 18 takes it as white noise, so P_ψ
    #: shrinks below it); this 1-σ is added in quadrature to the *reported* yaw σ
    #: (``attitude_sigma_rad``; a consider term, the filter is unchanged), deg
    att_yaw_consider_sigma_deg: float = 5.0
    #: with the heading from the air-relative velocity (att_wind_circle) the consider
    #: term is the wind's share σ_w/‖v − w‖ plus this in quadrature: sideslip and the
    #: wind's change within the fit's memory, which the circle model does not carry
    #: (the wind-corrected course of the real ALFA flights is still 1-5° off their
    #: recorded yaw with the wind fitted over the whole flight), deg
    att_yaw_air_consider_sigma_deg: float = 3.0
    #: let the GNSS heading correct roll, pitch and the x/y gyro bias through the
    #: cross-covariance (plain EKF). Off by default: course over ground is heading
    #: plus crab angle (the thesis's own caveat under eq. 19), a bias that must not
    #: leak into the gravity-referenced states; then only ψ and b_gz are updated.
    heading_aids_tilt: bool = False
    #: start the attitude only once the dynamics detector has seen a steady window
    #: (levelling on the accelerometer mid-manoeuvre gives an arbitrary error that
    #: nothing can remove until the next steady phase)
    init_requires_steady: bool = True
    #: subtract the centripetal acceleration ω × v^b (v^b from the position EKF)
    #: and the tangential acceleration V̇·v/‖v‖ (GNSS speed change) from the specific
    #: force before it is used as gravity direction and checked against 1 g — the
    #: a^b and ω × v terms of the single-structure measurement eq. (13), carried
    #: into the dual structure. Off = thesis §2.1.2 as printed (the detector alone).
    centripetal_compensation: bool = True
    #: also subtract ω × v from a *pre-filtered* (delayed) accelerometer, with the
    #: mean rate over [t-2τ, t]. Off: only the smooth tangential term V̇·v̂ is
    #: applied to filtered data — the rate-based term does not match an adaptively
    #: low-passed signal in turbulence (simulated 250 Hz flight, first 150 s:
    #: roll/pitch RMS 7.9/5.7° with it, 2.2/1.1° tangential only, 3.1/3.3° none).
    compensate_filtered_accel: bool = False
    #: above this |pitch| the Jacobian of eq. (16) is evaluated at this pitch, so
    #: tan θ and sec θ stay bounded (the state itself is propagated exactly);
    #: GNSS heading is not fused there (course says nothing about yaw near ±90°)
    euler_jacobian_max_pitch_deg: float = 80.0

    # --- dynamics detector (eq. 20-22) ---
    #: all three conditions must hold throughout this window
    dyn_window_s: float = 0.5
    #: condition 1: |‖f‖ - 1 g| below this, in g
    dyn_accel_threshold_g: float = 0.1
    #: condition 2: ‖ω - b‖ below this, deg/s
    dyn_gyro_threshold_deg_s: float = 10.0
    #: condition 3: |ψ̇| below this, deg/s
    dyn_heading_rate_threshold_deg_s: float = 5.0

    # --- position/velocity estimator (eq. 23-26), Appendix A.2 ---
    #: process noise on position, m/√s (A.2: 1 m)
    pos_q_pos_m: float = 1.0
    #: process noise on body velocity, m/s/√s (A.2: 5 m/s)
    pos_q_vel_m_s: float = 5.0
    #: process noise on accelerometer bias, g/√s (A.2: 50e-6 g)
    pos_q_accel_bias_g: float = 50e-6
    #: initial accelerometer-bias uncertainty, m/s²
    pos_p0_accel_bias_m_s2: float = 0.2
    #: GNSS horizontal / vertical position noise when the fix reports none, m
    gnss_r_pos_m: float = 2.0
    gnss_r_alt_m: float = 4.0
    #: body-down velocity measurement noise (eq. 25) when the fix reports none, m/s
    gnss_r_vel_down_m_s: float = 0.5
    #: receiver latency: a fix describes the position this long before its
    #: timestamp; positions are moved forward by v_GNSS·delay (ArduPilot's
    #: GPS_DELAY_MS plays this role, typically 0.2 s); 0 = take fixes as current
    gnss_delay_s: float = 0.0
    #: how much earlier than its arrival a fix timed at arrival is valid (GPS_RAW_INT
    #: with UNIX time_usec: GpsSample.time_from_arrival): its time is moved back by
    #: this before it is fused, as a late measurement (docs/ekf.md "Late
    #: measurements"). Fixes with the autopilot's own time stamp keep theirs. No log at
    #: hand is timed at arrival (all carry boot time), so 0 = not assumed; a receiver
    #: fix stamped by the autopilot is already 0.15-0.18 s late (gnss_nav_lag), one
    #: timed at arrival at least that, s
    gnss_arrival_delay_s: float = 0.0
    #: measure how late the receiver's fixes (GPS_RAW_INT) are stamped against the
    #: autopilot's time-stamped navigation velocity (GLOBAL_POSITION_INT), and fuse
    #: each fix at its stamp minus that (companion/ekf/gnss_nav_lag.py; memory and
    #: acceptance: gnss_lag_memory_s, gnss_lag_min_information); candidates 0 …
    #: gnss_nav_lag_max_s in 20 ms steps. Without GLOBAL_POSITION_INT see gnss_ahrs_lag;
    #: while no estimate is accepted the fixes keep their stamps
    gnss_nav_lag: bool = True
    gnss_nav_lag_max_s: float = 0.4
    #: while no GLOBAL_POSITION_INT has been seen measure the same lateness against the
    #: autopilot's attitude while it is there (the first GLOBAL_POSITION_INT switches it
    #: off for good, also with gnss_nav_lag off: such a log is fused as without it): the
    #: lag that best aligns the GNSS acceleration with the AHRS-rotated specific force,
    #: accepted only when it fits better than no lag by gnss_ahrs_lag_min_information
    #: (χ²-like), and frozen at the AHRS loss (companion/ekf/gnss_ahrs_lag.py; candidates
    #: as gnss_nav_lag's; informative pairs kept, outliers and quiet pairs skipped)
    gnss_ahrs_lag: bool = True
    gnss_ahrs_lag_min_information: float = 25.0
    #: ... and not before this effective number of informative pairs, (Σk)²/Σk²
    gnss_ahrs_lag_min_pairs: float = 30.0
    #: estimate the GNSS velocity's latency in flight for the GNSS-gravity measurement
    #: (companion/ekf/gnss_lag.py: the lag that best aligns velocity increments with
    #: the gyro-frame specific force, attitude-free); until it is known, and for the
    #: positions, gnss_delay_s is used. Off: gnss_delay_s throughout
    gnss_lag_estimate: bool = False
    #: candidate lags gnss_lag_min_s … gnss_lag_max_s in steps of gnss_lag_step_s, s
    #: (negative: the velocity's stamp is earlier than the IMU's for the same instant)
    gnss_lag_min_s: float = -0.2
    gnss_lag_max_s: float = 0.4
    gnss_lag_step_s: float = 0.05
    #: forgetting time of the alignment residuals, s
    gnss_lag_memory_s: float = 60.0
    #: the residual's spread over the candidates (normalised, χ²-like) needed before
    #: the estimate is used: straight steady flight does not show the lag
    gnss_lag_min_information: float = 9.0
    #: a GNSS outage starts this long after the last accepted fix, s
    gnss_timeout_s: float = 1.0
    #: "perfect measurement" v_y = v_z = 0 during outages: noise (m/s) and rate (Hz)
    perfect_measurement_r_m_s: float = 0.5
    perfect_measurement_rate_hz: float = 5.0
    #: pseudo-measure the lateral/vertical body velocity *held* from before the
    #: outage (a 10 s average while GNSS was valid) instead of exactly zero. The
    #: thesis's zero assumes no sideslip and no vertical body velocity; at an angle
    #: of attack α the body-z ground velocity is ≈ V·sin α (1.3 m/s at 25 m/s and
    #: 3°), which a zero pseudo-measurement turns into a climb-rate error.
    perfect_measurement_hold: bool = True

    # --- GNSS validation (eq. 27-28) ---
    #: history used for the quadratic prediction, s
    gnss_validation_window_s: float = 2.0
    #: fixes deviating more than this from the prediction are discarded, m
    gnss_validation_threshold_m: float = 10.0
    #: fewest fixes in the window before validation is attempted
    gnss_validation_min_points: int = 4

    # --- timing ---
    #: rate of the attitude EKF steps, Hz (EKF3's down-sampling): faster IMUs are
    #: pre-integrated — the rotation over each step composed from the samples, coning
    #: included (companion/ekf/preintegration.py) — so the per-sample cost is only the
    #: real-time propagation, which still gives a fresh attitude at every IMU sample.
    #: At or below this rate every sample is a step, exactly as with 0 (one step per
    #: IMU sample). 0 or 1-1000 Hz; measurements in docs/ekf.md
    filter_rate_hz: float = 50.0
    #: integrate the gyro with the trapezoidal rule (mean of the previous and the
    #: current rate over each interval) instead of the current rate alone: second
    #: order, which matters for 10 Hz telemetry snapshots of fast rates
    gyro_trapezoidal: bool = True
    #: rate of the position/velocity EKF steps, Hz (mean specific force and rate)
    position_rate_hz: float = 25.0
    #: longest IMU interval integrated, s. Every interval up to this is integrated
    #: in full (sub-steps below); a longer gap re-initialises the filters, counted
    #: as ``long_gap_reinit`` with ``last_reinit`` in the diagnostics. Until issue 13
    #: each step was *clamped* to 0.1 s, so a 2.5 Hz IMU integrated 0.1 s of every
    #: 0.4 s. 1 s: with a linearly interpolated rate the angle error of one interval
    #: grows as dt³·|ω̈|/12 (docs/ekf.md), 2.5× the 0.4 s of 2.5 Hz telemetry.
    max_dt_s: float = 1.0
    #: long intervals are integrated in sub-steps of at most this, s, with the rate
    #: interpolated linearly between the two samples (gyro_trapezoidal)
    max_substep_s: float = 0.05
    #: scale of the interpolation process noise (|Δω|·dt)²/12 added per IMU interval
    #: (1 = the uniform-change model of DelayedAttitudeEstimator.step; 0 = off)
    att_q_interp_scale: float = 1.0
    #: the clock going back by more than this resets the filters (a reboot), s;
    #: smaller backsteps are skipped as out of order
    reset_gap_s: float = 1.0
    #: accelerometer delays above this are clamped (ring-buffer length), s
    max_delay_s: float = 1.0
    #: report the attitude at the epoch's time, carried from the last IMU sample
    #: by the forecast bias-corrected rate (DelayedAttitudeEstimator.attitude_at);
    #: off = the attitude of the last IMU sample, held (up to 0.4 s old at 2.5 Hz)
    output_at_epoch: bool = True
    #: memory of the per-axis rate correlation that forecasts the rate over that carry
    #: (Gauss-Markov, rate_forecast.py), s; 0 = the last rate held
    output_rate_memory_s: float = 60.0
    #: attitude is reported as unavailable when the IMU is older than this, s
    max_output_age_s: float = 0.5
    #: … or this many measured IMU intervals (median of the last 15), whichever is
    #: longer, up to max_dt_s: at a 2 Hz IMU 0.5 s is the interval itself
    #: (output_age.py); 0 = the fixed limit alone
    max_output_age_intervals: float = 1.5
    #: a GNSS fix the filter's clock has passed (released on arrival, or waiting for
    #: the next filter step) is fused as of its own time: the heading is moved to the
    #: filter's time with the gyro increment, the position with the fix's velocity
    #: (docs/ekf.md "Late measurements"); false = fused as if valid at the filter's time
    fuse_late_at_own_time: bool = True
    #: fusion horizon H: the attitude filter's clock runs at least this far behind the
    #: newest IMU sample (the output is carried to it by the gyro, thesis Fig. 8.1), so a
    #: GNSS fix up to H late — stamped at arrival at the autopilot and moved back by
    #: gnss_nav_lag, or held up by the link — is fused in order, not transported
    #: (fusion_horizon.py); 0 = the clock follows the accelerometer delay alone, s
    att_fusion_horizon_s: float = 0.0

    def __post_init__(self) -> None:
        positive = ("att_q_angle_deg", "att_r_accel_mg", "att_r_heading_deg",
                    "att_p0_angle_deg", "att_p0_bias_deg_s", "dyn_window_s",
                    "gnss_r_pos_m", "gnss_r_alt_m", "gnss_r_vel_down_m_s",
                    "perfect_measurement_r_m_s", "gnss_validation_window_s",
                    "gnss_validation_threshold_m", "max_dt_s", "max_substep_s", "reset_gap_s", "gnss_r_vel_m_s",
                    "att_gnss_gravity_r_accel_m_s2", "att_gnss_gravity_r_vertical_m_s2",
                    "init_gnss_yaw_sigma_deg",
                    "att_r_airspeed_m_s", "att_p0_wind_m_s", "att_wind_release_m_s",
                    "att_wind_circle_r_m_s", "att_wind_circle_release_m_s")
        for name in positive:
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0")
        if self.att_r_accel_mg < 0.1:  # a near-zero R makes the innovation covariance singular
            raise ValueError("att_r_accel_mg must be >= 0.1")
        # noise terms beyond physical sense overflow the covariance algebra
        if self.att_q_wind_m_s < 0.0:
            raise ValueError("att_q_wind_m_s must be >= 0")
        if self.att_wind_circle_q_wind_m_s < 0.0 or self.att_wind_circle_q_airspeed_m_s < 0.0:
            raise ValueError("att_wind_circle_q_wind_m_s and _q_airspeed_m_s must be >= 0")
        if not 0.0 <= self.max_output_age_intervals <= 10.0:
            raise ValueError("max_output_age_intervals must be in [0, 10]")
        if not 0.0 <= self.output_rate_memory_s <= 3600.0:
            raise ValueError("output_rate_memory_s must be in [0, 3600] s")
        if not 0.0 <= self.att_yaw_air_consider_sigma_deg <= 90.0:
            raise ValueError("att_yaw_air_consider_sigma_deg must be in [0, 90]")
        if not 0.0 <= self.att_gnss_gravity_yaw_consider_deg <= 90.0:
            raise ValueError("att_gnss_gravity_yaw_consider_deg must be in [0, 90]")
        if not 0.0 <= self.att_gnss_gravity_yaw_consider_time_s <= 3600.0:
            raise ValueError("att_gnss_gravity_yaw_consider_time_s must be in [0, 3600]")
        for name, high in (("att_q_angle_deg", 100.0), ("att_q_bias_rad_s", 1.0),
                           ("att_r_airspeed_m_s", 100.0), ("att_q_wind_m_s", 10.0),
                           ("att_p0_wind_m_s", 100.0), ("att_wind_circle_r_m_s", 100.0),
                           ("att_wind_circle_q_wind_m_s", 10.0), ("att_wind_circle_q_airspeed_m_s", 10.0),
                           ("att_r_accel_mg", 1e4), ("att_r_heading_deg", 180.0),
                           ("pos_q_pos_m", 1e3), ("pos_q_vel_m_s", 1e3), ("pos_q_accel_bias_g", 1.0),
                           ("gnss_r_pos_m", 1e4), ("gnss_r_alt_m", 1e4), ("gnss_r_vel_down_m_s", 1e3),
                           ("perfect_measurement_r_m_s", 1e3),
                           # GNSS-gravity noise: beyond these the 3×3 innovation
                           # covariance is numerically singular (σ_v² ≫ 1/eps × R_accel)
                           ("gnss_r_vel_m_s", 100.0), ("att_gnss_gravity_r_accel_m_s2", 1e3),
                           ("att_gnss_gravity_r_vertical_m_s2", 1e3)):
            if getattr(self, name) > high:
                raise ValueError(f"{name} must be <= {high:g}")
        if not (self.filter_rate_hz == 0.0 or 1.0 <= self.filter_rate_hz <= 1000.0):
            raise ValueError(f"filter_rate_hz must be 0 (a filter step per IMU sample) or in "
                             f"[1, 1000] Hz, got {self.filter_rate_hz!r}")
        if not 0.0 < self.position_rate_hz <= 1000.0:
            raise ValueError(f"position_rate_hz must be in (0, 1000] Hz, got {self.position_rate_hz!r}")
        if not self.att_course_bias_p0_deg > 0.0:
            raise ValueError("att_course_bias_p0_deg must be > 0")
        if not self.att_course_bias_q_deg >= 0.0:
            raise ValueError("att_course_bias_q_deg must be >= 0")
        if not 0.0 <= self.att_course_bias_per_turn <= 1.0:
            raise ValueError("att_course_bias_per_turn must be in [0, 1]")
        if not 0.0 <= self.gnss_arrival_delay_s <= 0.5:
            raise ValueError("gnss_arrival_delay_s must be in [0, 0.5] s (the late-fusion "
                             "reach is 1 s)")
        if not 0.04 <= self.gnss_nav_lag_max_s <= 0.5:
            raise ValueError("gnss_nav_lag_max_s must be in [0.04, 0.5] s")
        if not self.gnss_lag_step_s > 0.0:
            raise ValueError("gnss_lag_step_s must be > 0")
        if not self.gnss_lag_memory_s > 0.0:
            raise ValueError("gnss_lag_memory_s must be > 0")
        if not self.gnss_ahrs_lag_min_information > 0.0:
            raise ValueError("gnss_ahrs_lag_min_information must be > 0")
        if not self.gnss_ahrs_lag_min_pairs >= 1.0:
            raise ValueError("gnss_ahrs_lag_min_pairs must be >= 1")
        if not -1.0 <= self.gnss_lag_min_s <= 1.0:
            raise ValueError("gnss_lag_min_s must be in [-1, 1] s")
        if not self.gnss_lag_min_s < self.gnss_lag_max_s <= 1.0:
            raise ValueError("gnss_lag_max_s must be in (gnss_lag_min_s, 1] s")
        if (self.gnss_lag_max_s - self.gnss_lag_min_s) / self.gnss_lag_step_s > 100:
            raise ValueError("gnss_lag_step_s: at most 100 candidate lags between "
                             "gnss_lag_min_s and gnss_lag_max_s")
        if not 0.0 < self.euler_jacobian_max_pitch_deg < 90.0:
            raise ValueError("euler_jacobian_max_pitch_deg must be in (0, 90)")
        if self.gnss_validation_min_points < 3:
            raise ValueError("gnss_validation_min_points must be >= 3 (quadratic fit)")
        if self.max_delay_s < 0.0:
            raise ValueError("max_delay_s must be >= 0")
        for name in ("att_gnss_gravity_gate_nis", "att_accel_gate_nis"):
            # a χ² bound below 1 rejects nearly every update (the mean NIS is its dof)
            gate = getattr(self, name)
            if not (gate == 0.0 or 1.0 <= gate < float("inf")):
                raise ValueError(f"{name} must be 0 (no gate) or a finite χ² bound >= 1, "
                                 f"got {gate!r}")
        if not 0.0 <= self.att_accel_gate_timeout_s <= 3600.0 or self.att_accel_gate_timeout_count < 1 \
                or not 0.0 < self.att_accel_gate_timeout_max_turn_deg_s <= 90.0:
            raise ValueError("att_accel_gate_timeout_s must be in [0, 3600] s, "
                             "att_accel_gate_timeout_count >= 1 and "
                             "att_accel_gate_timeout_max_turn_deg_s in (0, 90]")
        if not 0.0 <= self.att_fusion_horizon_s <= 0.5:
            raise ValueError("att_fusion_horizon_s must be in [0, 0.5] s (the late-fusion "
                             "reach is 1 s)")


register_section("ekf", EkfConfig, order=50)
