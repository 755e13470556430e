"""§2.7 without airspeed (issue 13): the frontend's wind learned from the GPS velocity
across the trusted AHRS heading (estimators/wind.CrossTrackWind), and its σ growing
while frozen after the AHRS is lost."""

import dataclasses
import math

import pytest

from companion.estimators.base import Inputs
from companion.estimators.config import EstimatorsConfig
from companion.estimators.heading import HeadingGpsWind
from companion.estimators.wind import WindLearner

WIND = (2.5, -1.5)


def epochs(seconds, turn_deg_s, rate_hz=10.0, airspeed=lambda t: 18.0 + 2.0 * math.sin(t / 7.0)):
    """Inputs of a constant-rate turn with a varying air speed (no TAS given)."""
    for k in range(int(seconds * rate_hz)):
        t = k / rate_hz
        psi = 0.3 + math.radians(turn_deg_s) * t
        va = airspeed(t)
        vel = (va * math.cos(psi) + WIND[0], va * math.sin(psi) + WIND[1])
        yield t, psi, Inputs(now=t, gps_vel_ne=vel, ahrs_heading=psi)


def test_turn_teaches_the_wind_without_airspeed():
    cfg = EstimatorsConfig()
    learner = WindLearner(cfg)
    for _, _, x in epochs(60.0, 10.0):
        learner.update(x)
    assert learner.ready
    assert learner.wind_ne[0] == pytest.approx(WIND[0], abs=0.1)
    assert learner.wind_ne[1] == pytest.approx(WIND[1], abs=0.1)
    # §2.7 with it removes the crab angle (up to 9° here) after the AHRS is gone
    est = HeadingGpsWind(cfg)
    est.wind_sigma = learner.sigma_at(60.0)
    for t, psi, x in epochs(20.0, -6.0):
        x.wind_ne, x.ahrs_heading = learner.wind_ne, None
        value, sigma = est.compute(x)
        assert abs(math.degrees(math.atan2(math.sin(value - psi), math.cos(value - psi)))) < 1.0


def test_straight_leg_leaves_it_unlearned_and_the_switch_turns_it_off():
    learner = WindLearner(EstimatorsConfig())
    for _, _, x in epochs(60.0, 0.0):
        learner.update(x)
    assert learner.wind_ne is None and not learner.ready
    off = WindLearner(dataclasses.replace(EstimatorsConfig(), wind_without_airspeed=False))
    for _, _, x in epochs(60.0, 10.0):
        off.update(x)
    assert off.wind_ne is None


def test_frozen_wind_sigma_grows_with_age():
    learner = WindLearner(EstimatorsConfig())
    for _, _, x in epochs(60.0, 10.0):
        learner.update(x)
    fresh = learner.sigma_at(learner.learned_at_s)
    assert fresh == pytest.approx(learner.sigma_m_s)
    later = learner.sigma_at(learner.learned_at_s + 100.0)
    assert later == pytest.approx(math.hypot(fresh, 0.2 * 10.0))
    with pytest.raises(ValueError):
        dataclasses.replace(EstimatorsConfig(), wind_drift_m_s=-1.0)
