"""Published accuracy figures the report compares a replay against.

Kosacki, K. & Tomczyk, A. (2022). "Application of analytical redundancy of
measurements to increase the reliability of aircraft attitude control". Aviation,
Vilnius Gediminas Technical University (CC BY 4.0). Table 1, "Mean square error of
estimation", flight-test data of the MP-02A Czajka recorded at 10 Hz.

The paper's column is headed "mean square error value [deg]"; a value in degrees is
a root-mean-square, so the report shows it beside our RMS error.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

CITATION = ("Kosacki K., Tomczyk A. (2022), \u201cApplication of analytical redundancy "
            "of measurements to increase the reliability of aircraft attitude "
            "control\u201d, Aviation (VGTU), Table 1")


@dataclass(frozen=True)
class PaperRow:
    """One row of Kosacki & Tomczyk Table 1 and the estimate column that implements it."""

    number: int
    variable: str  # "Roll angle", "Pitch angle", ...
    section: str  # sub-chapter describing the algorithm, e.g. "2.3"
    rms_deg: float
    column: str  # estimates.csv column of our implementation


#: Table 1 of Kosacki & Tomczyk, in its own row order.
TABLE_1: Tuple[PaperRow, ...] = (
    PaperRow(1, "Roll angle", "2.3", 2.1, "roll_yaw_rate_deg"),
    PaperRow(2, "Roll angle", "2.4", 1.2, "roll_track_rate_deg"),
    PaperRow(3, "Roll angle", "2.5", 3.3, "roll_mag_heading_rate_deg"),
    PaperRow(4, "Pitch angle", "2.1", 1.6, "pitch_accel_deg"),
    PaperRow(5, "Pitch angle", "2.2", 2.7, "pitch_fpa_aoa_deg"),
    PaperRow(6, "Heading", "2.7", 10.8, "heading_gps_wind_deg"),
    PaperRow(7, "Track angle", "2.6", 13.4, "track_wind_deg"),
)

#: Estimates that are not in Table 1 but have a known algorithm reference.
#: The accuracy table lists them in this order after the Table 1 rows.
OTHER_SECTIONS = {
    "roll_deg": ("Roll angle", "virtual output"),
    "pitch_deg": ("Pitch angle", "virtual output"),
    "heading_deg": ("Heading", "virtual output"),
    "ekf_roll_deg": ("Roll angle", "Alam thesis ch.5 EKF"),
    "ekf_pitch_deg": ("Pitch angle", "Alam thesis ch.5 EKF"),
    "ekf_yaw_deg": ("Heading", "Alam thesis ch.5 EKF"),
    "groundspeed_wind_m_s": ("Ground speed", "Kosacki & Tomczyk \u00a72.6"),
    "roll_gravity_deg": ("Roll angle", "companion: gravity direction"),
    "pitch_gravity_deg": ("Pitch angle", "companion: gravity direction"),
    "heading_gps_course_deg": ("Heading", "companion: GPS course"),
    "heading_mag_deg": ("Heading", "companion: magnetometer"),
}

