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
    assert AttitudeEkf(load_config(None).ekf).n == 7  # the defaults since issue 13, fourth pass


OLD_DEFAULTS = EXAMPLE.with_name("ekf-course-as-heading.toml")


def test_the_defaults_are_the_course_bias_keys_and_the_old_ones_are_an_example():
    """The example's four keys are the defaults; ekf-course-as-heading.toml gives back
    the six-state filter that took the course for the heading."""
    defaults, example, old = (load_config(p).ekf for p in (None, EXAMPLE, OLD_DEFAULTS))
    keys = ("att_course_bias_state", "att_gnss_gravity_aids_yaw", "gnss_nav_lag",
            "att_gnss_gravity_yaw_consider_deg")
    assert [getattr(defaults, k) for k in keys] == [getattr(example, k) for k in keys]
    assert not (old.att_course_bias_state or old.att_gnss_gravity_aids_yaw or old.gnss_nav_lag)
    assert old.att_gnss_gravity_yaw_consider_deg == 5.0
    assert AttitudeEkf(old).n == 6
