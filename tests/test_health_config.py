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
    assert monitor[0].checks.by_name["airspeed~gps_wind"].residual.spec.enter_k == 6.0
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


def test_pipeline_passes_the_estimators_sensor_map():
    """The monitor learns which sensors each estimator reads from the pipeline
    (issue 17: no import of the estimators for their side effects)."""
    monitor = build_components(config_from_mapping({}))[-1]
    voters = monitor.checks.estimator_sensors
    assert voters["roll_yaw_rate"] == ("imu", "gyro") and voters["heading_mag"] == ("mag",)
    assert "track_wind" not in voters  # not an attitude: never voted
    assert "roll_yaw_rate" in monitor.estimate_sources and "gyro" not in monitor.estimate_sources
    alone = HealthMonitor()
    assert alone.checks.estimator_sensors == {} and alone.estimate_sources == {"ekf", "coordinated_flight", "gravity_reference"}


def test_health_package_does_not_import_the_estimators():
    import subprocess
    import sys
    code = ("import sys, companion.health; "
            "print(sorted(m for m in sys.modules if m.startswith('companion.estimators')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout
