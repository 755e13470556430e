"""Config section ``[health]``: thresholds and timings of the health monitor."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class HealthConfig:
    """Config section ``[health]``: thresholds and timings (docs/health.md §6)."""

    #: master switch: when false the monitor publishes nothing (all sensors usable)
    enabled: bool = True
    # --- residual tests (units of σ) -----------------------------------------
    #: a cross-check becomes active above enter_k σ and clears below exit_k σ
    enter_k: float = 5.0
    exit_k: float = 3.0
    #: an isolated residual above hard_k σ fails the sensor at once
    hard_k: float = 12.0
    #: seconds of data a residual needs before it is judged (σ is learned first)
    residual_warmup_s: float = 20.0
    # --- state machine (seconds) -----------------------------------------------
    #: a soft finding must persist this long for SUSPECT ...
    suspect_after_s: float = 0.5
    #: ... and this long for FAILED
    fail_after_s: float = 3.0
    #: clean time before SUSPECT -> OK and FAILED -> RECOVERING
    clear_after_s: float = 2.0
    #: further clean time before RECOVERING -> OK
    recover_after_s: float = 10.0
    #: a sensor with no data this long after the first sample of any sensor is
    #: reported ``absent`` (the vehicle does not have it), never failed
    absent_after_s: float = 5.0
    # --- validators --------------------------------------------------------------
    #: timeout = clamp(timeout_factor · median sample interval, min, max)
    timeout_factor: float = 3.0
    min_timeout_s: float = 0.35
    max_timeout_s: float = 1.0  # hard failures detected within 1 s (issue 7); real 2.5 Hz ATTITUDE gaps reach 0.62 s
    #: identical consecutive samples (and hold time) that make a signal "stuck"
    stuck_repeats: int = 3
    stuck_min_s: float = 0.3
    #: RMS of the high-passed signal above this many times its learned baseline
    noise_ratio: float = 4.0
    # --- GPS jump ----------------------------------------------------------------
    jump_k: float = 8.0
    jump_min_m: float = 8.0
    #: magnetic heading vs GPS-derived heading (needs a compass-deviation model to
    #: be reliable; off by default, see docs/health.md)
    mag_gps_heading_check: bool = False
    #: compass field change vs the change the AHRS body rates explain
    #: (``mag~ahrs_rotation``: a disturbance perpendicular to the Earth field)
    mag_rotation_check: bool = True
    #: slope of the gyro − AHRS rate residual on the AHRS rate (``gyro~ahrs_rate.scale``:
    #: a gyro scale error, seen in turbulence before the next turn)
    gyro_scale_check: bool = True

    def __post_init__(self) -> None:
        if not 0.0 < self.exit_k < self.enter_k <= self.hard_k:
            raise ValueError("need 0 < exit_k < enter_k <= hard_k (hysteresis)")
        for name in ("suspect_after_s", "fail_after_s", "clear_after_s", "recover_after_s",
                     "absent_after_s", "min_timeout_s", "max_timeout_s", "stuck_min_s"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0")
        if self.min_timeout_s > self.max_timeout_s:
            raise ValueError("min_timeout_s must be <= max_timeout_s")
        if self.stuck_repeats < 1 or self.noise_ratio <= 1.0:
            raise ValueError("stuck_repeats >= 1 and noise_ratio > 1 required")
