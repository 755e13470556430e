"""The per-quantity provider selector on its own: order, health, switch-up hold,
each switch announced once."""

import pytest

from companion.core import EpochFrame, SensorCache
from companion.estimators.base import Estimate
from companion.estimators.selector import ProviderSelector
from companion.health_types import HealthState, SensorHealth

SENSORS = {"ahrs": ("ahrs",), "ekf": ("imu", "gyro"), "track": ("gps",), "yaw": ("gyro",)}


def _frame(t, failed=()):
    health = {s: SensorHealth(s, HealthState.FAILED) for s in failed}
    return EpochFrame(time_s=t, log_time_s=t, cache=SensorCache(), health=health)


def _selector(hold=1.0):
    return ProviderSelector({"roll": ("ahrs", "ekf", "track", "yaw")}, SENSORS, hold)


def test_first_valid_provider_in_order_wins_and_failed_sensors_are_skipped():
    sel = _selector()
    cands = {"ahrs": Estimate(0.1, 0.01), "ekf": Estimate(0.2, 0.02), "track": Estimate(0.3, 0.03)}
    assert sel.choose("roll", cands, _frame(0.0)) == ("ahrs", cands["ahrs"])
    # the AHRS failed: the EKF; gyro failed too: the EKF needs it, so the track estimator
    assert sel.choose("roll", cands, _frame(0.1, failed=("ahrs",)))[0] == "ekf"
    assert sel.choose("roll", cands, _frame(0.2, failed=("ahrs", "gyro")))[0] == "track"
    assert sel.choose("roll", {}, _frame(0.3)) is None
    assert sel.current["roll"] is None


def test_switch_up_waits_for_the_hold_and_each_switch_is_announced_once():
    sel = _selector(hold=1.0)
    ekf, ahrs = Estimate(0.2, 0.02), Estimate(0.1, 0.01)
    msgs = []
    for i in range(40):  # 0.1 s epochs: EKF only until 1.0 s, then the AHRS comes back
        t = 0.1 * i
        frame = _frame(t)
        cands = {"ekf": ekf} if t < 1.0 else {"ekf": ekf, "ahrs": ahrs}
        name, _ = sel.choose("roll", cands, frame)
        msgs += frame.diagnostics.get("frontend_switches", [])
        if 1.0 <= t < 1.95:
            assert name == "ekf", t  # the better provider must be valid 1 s first
        if t >= 2.05:
            assert name == "ahrs", t
    assert msgs == ["roll: none -> ekf", "roll: ekf -> ahrs"]
    assert sel.switch_count == 2


def test_switch_up_is_immediate_when_the_current_provider_is_gone():
    sel = _selector(hold=5.0)
    sel.choose("roll", {"ekf": Estimate(0.2, 0.02)}, _frame(0.0))
    name, _ = sel.choose("roll", {"ahrs": Estimate(0.1, 0.01)}, _frame(0.1))
    assert name == "ahrs"  # no hold when there is nothing else to keep


def test_unknown_provider_is_rejected():
    with pytest.raises(ValueError, match="unknown provider 'bogus'"):
        ProviderSelector({"roll": ("ahrs", "bogus")}, SENSORS, 1.0)
