"""examples/ekf-course-bias.toml (README, docs/ekf.md): it loads, sets what it says,
and the course-bias state is really in the filter it builds."""

from pathlib import Path

from companion.config import load_config
from companion.ekf.attitude import AttitudeEkf

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "ekf-course-bias.toml"


def test_the_course_bias_example_loads_and_builds_a_seven_state_filter():
    config = load_config(EXAMPLE)
    ekf = config.ekf
    assert ekf.att_course_bias_state and ekf.att_gnss_gravity_aids_yaw and ekf.gnss_nav_lag
    assert ekf.att_gnss_gravity_yaw_consider_deg == 2.5
    assert AttitudeEkf(ekf).n == 7  # state 6 is the crab angle
    assert AttitudeEkf(load_config(None).ekf).n == 6  # the defaults leave it out
