"""The [health] config section: registered, validated, reaches the monitor."""

import pytest

from companion.config import ConfigError, config_from_mapping
from companion.health import HealthConfig, HealthMonitor
from companion.pipeline import build_components


def test_section_registered_and_applied():
    cfg = config_from_mapping({"health": {"enter_k": 6.0, "exit_k": 2.5, "max_timeout_s": 1.0}})
    assert isinstance(cfg.health, HealthConfig) and cfg.health.enter_k == 6.0
    monitor = [c for c in build_components(cfg) if c.name == "health"]
    assert len(monitor) == 1 and build_components(cfg)[-1].name == "health"  # runs last
    assert monitor[0].checks.r_air.spec.enter_k == 6.0
    assert monitor[0].specs["accel"].max_timeout_s == 1.0


def test_bad_values_are_errors_naming_the_key():
    with pytest.raises(ConfigError, match="enter_k"):
        config_from_mapping({"health": {"enter_k": "high"}})
    with pytest.raises(ConfigError, match="hysteresis"):
        config_from_mapping({"health": {"enter_k": 3.0, "exit_k": 4.0}})
    with pytest.raises(ConfigError, match="unknown key"):
        config_from_mapping({"health": {"nonsense": 1}})


def test_disabled_monitor_publishes_nothing():
    from companion.core import Core
    from companion.samples import ImuSample

    core = Core([HealthMonitor(HealthConfig(enabled=False))])
    snap = core.push(ImuSample(1.0, 1.0, (0.0, 0.0, -9.81), (0.0, 0.0, 0.0)))
    assert "health" not in snap.diagnostics and snap.events == ()
