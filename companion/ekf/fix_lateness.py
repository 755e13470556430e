"""Which measured lateness a receiver fix is fused with (issue 13, docs/ekf.md "GNSS time stamps").

Two measurements of how late GPS_RAW_INT is stamped: against the autopilot's
navigation velocity (:mod:`.gnss_nav_lag`, GLOBAL_POSITION_INT) and, where that
message never comes, against the AHRS-rotated specific force while the AHRS is
there (:mod:`.gnss_ahrs_lag`). The first GLOBAL_POSITION_INT switches the AHRS
one off for good (also with ``gnss_nav_lag`` off), so a log with the navigation
solution is fused exactly as without the AHRS-based estimate.
"""

from __future__ import annotations

from typing import Optional

from ..samples import PRIMARY_AHRS_SOURCES, AttitudeSample, GpsSample
from .gnss_ahrs_lag import AhrsFixLag
from .gnss_nav_lag import NavVelocityLag


class FixLateness:
    """The receiver fixes' measured lateness: GLOBAL_POSITION_INT first, else the AHRS."""

    def __init__(self, config) -> None:
        #: against GLOBAL_POSITION_INT (gnss_nav_lag)
        self.nav = NavVelocityLag.from_config(config) if config.gnss_nav_lag else None
        #: against the AHRS while no GLOBAL_POSITION_INT comes (gnss_ahrs_lag)
        self.ahrs = AhrsFixLag.from_config(config) if config.gnss_ahrs_lag else None

    def add_nav(self, sample: GpsSample) -> None:
        """One navigation-solution sample (GLOBAL_POSITION_INT): timing only."""
        self.ahrs = None  # a log with the navigation solution: not the AHRS's case
        if self.nav is None:
            return
        vel = sample.vel_ne_m_s
        if vel is not None:
            self.nav.add_nav(sample.time_s, vel[0], vel[1])

    def add_attitude(self, sample: AttitudeSample) -> None:
        """The autopilot's primary attitude (not AHRS2/AHRS3: other estimators)."""
        if self.ahrs is not None and sample.source in PRIMARY_AHRS_SOURCES:
            self.ahrs.add_attitude(sample.time_s, sample.roll_rad, sample.pitch_rad, sample.yaw_rad)

    def add_imu(self, time_s: float, f_body) -> None:
        if self.ahrs is not None:
            self.ahrs.add_imu(time_s, f_body)

    def set_ahrs_usable(self, usable: bool) -> None:
        """The health monitor's verdict on the AHRS: a failed one is not a reference."""
        if self.ahrs is not None:
            self.ahrs.ahrs_usable = usable

    def add_fix(self, gps: GpsSample) -> Optional[float]:
        """A receiver fix (finite time stamp): fed to the estimators; the lateness
        measured so far, None while neither knows it."""
        vel = gps.vel_ne_m_s
        if vel is None:
            return self.lag_s
        if self.nav is not None:
            self.nav.add_fix(gps.time_s, vel[0], vel[1])
        if self.ahrs is not None:
            self.ahrs.add_fix(gps.time_s, vel[0], vel[1], gps.speed_acc_m_s)
        return self.lag_s

    def ahrs_diagnostics(self) -> Optional[dict]:
        """The AHRS-based estimate's counts (pairs scored, skipped as quiet, rejected as
        outliers) and statistics; None once GLOBAL_POSITION_INT switched it off."""
        a = self.ahrs
        if a is None:
            return None
        return {"pairs": a.pairs, "quiet": a.quiet, "outliers": a.outliers,
                "n_eff": round(a.n_eff, 1), "information": round(a.information, 1),
                "z": round(a.z, 2), "lag_s": a.lag_s}

    @property
    def lag_s(self) -> Optional[float]:
        if self.nav is not None and self.nav.lag_s is not None:
            return self.nav.lag_s
        return None if self.ahrs is None else self.ahrs.lag_s
