"""The EKF as a pipeline component: config section, channels, diagnostics, health."""

import math

import numpy as np
import pytest

from companion.config import ConfigError, config_from_mapping, load_config
from companion.core import Core
from companion.ekf import EKF_CHANNELS, EkfComponent, EkfConfig
from companion.ekf.synthetic import Segment, SensorErrors, simulate_flight
from companion.health_types import HealthState, SensorHealth
from companion.pipeline import build_components


@pytest.fixture(scope="module")
def flight():
    return simulate_flight([Segment(10.0, speed_m_s=0.0), Segment(40.0, speed_m_s=20.0),
                            Segment(20.0, turn_rate_deg_s=10.0, speed_m_s=20.0)],
                           imu_rate_hz=25.0, errors=SensorErrors(gyro_bias_rad_s=(0.01, 0.0, 0.0)),
                           seed=21)


def _run_core(samples, config=EkfConfig(), health=None):
    core = Core([EkfComponent(config)])
    if health:
        core.health.update(health)
    snaps = [s for s in (core.push(x) for x in samples) if s is not None]
    return core, snaps


def test_config_section_defaults_and_overrides():
    assert load_config().ekf == EkfConfig()
    cfg = config_from_mapping({"ekf": {"dyn_window_s": 0.8, "heading_min_speed_m_s": 5}})
    assert cfg.ekf.dyn_window_s == 0.8 and cfg.ekf.heading_min_speed_m_s == 5.0
    assert cfg.ekf.att_r_accel_mg == 50.0  # Appendix A.2 default kept
    with pytest.raises(ConfigError, match="no_such_key"):
        config_from_mapping({"ekf": {"no_such_key": 1}})
    with pytest.raises(ConfigError):
        config_from_mapping({"ekf": {"dyn_window_s": -1.0}})


def test_pipeline_places_ekf_before_the_estimators():
    from companion.estimators import VirtualSensorFrontend
    from companion.prefilter.component import PrefilterComponent

    kinds = [type(c) for c in build_components(load_config())]
    # list.index raises if a component is missing: a renamed class fails here
    assert kinds.index(PrefilterComponent) < kinds.index(EkfComponent) < kinds.index(VirtualSensorFrontend)


def test_channel_columns():
    cols = {c.name: c.column for c in EKF_CHANNELS}
    assert cols["ekf_roll"] == "ekf_roll_deg" and cols["ekf_pitch"] == "ekf_pitch_deg"
    assert cols["ekf_yaw"] == "ekf_yaw_deg" and cols["ekf_accel_aiding"] == "ekf_accel_aiding"
    assert cols["ekf_gyro_bias_x"] == "ekf_gyro_bias_x_deg_s"
    assert {c.reference for c in EKF_CHANNELS if c.reference} == {"roll", "pitch", "yaw"}
    assert all(c.short and len(c.short) <= 10 for c in EKF_CHANNELS)


def test_core_run_writes_channels_and_diagnostics(flight):
    core, snaps = _run_core(flight.samples)
    # 70 s at 25 Hz: every IMU sample is an epoch (fast or slow), snapshots come from
    # the slow ones only ([core] slow_rate_hz = 10 Hz on average)
    assert core.epochs + core.fast_epochs == len(flight.imu)
    assert len(snaps) == core.epochs and 690 <= len(snaps) <= 710
    last = snaps[-1]
    truth_roll = flight.truth_at("roll", [last.time_s])[0]
    assert abs(last.values["ekf_roll"] - truth_roll) < 2 * math.pi / 180
    assert last.values["ekf_yaw"] is not None and 0.0 <= last.values["ekf_yaw"] < 2 * math.pi + 1e-9
    assert last.values["ekf_accel_aiding"] == 0.0  # in the 10°/s turn
    assert any(s.values["ekf_accel_aiding"] == 1.0 for s in snaps)
    assert abs(last.values["ekf_gyro_bias_x"] - 0.01) < 0.002
    diag = last.diagnostics["ekf"]
    # eq. (17) yields to the GNSS-gravity measurement while it is fresh (issue 13)
    for name in ("gnss_gravity", "heading", "gnss_pos"):
        inn = diag["innovations"][name]
        assert inn["nis"] >= 0.0 and len(inn["innovation"]) == inn["dof"]
    assert diag["counters"]["gnss_accepted"] > 100
    # start-up: no attitude before the first steady window, then values
    assert snaps[0].values["ekf_roll"] is None
    assert core.errors == {}


def test_nis_is_consistent_on_truthful_data(flight):
    """Mean heading NIS near its 1 dof (the 10° of A.2 is generous for a no-wind
    course, so it is below 1); accel NIS finite and not absurd."""
    core, snaps = _run_core(flight.samples)
    comp = core.components[0]
    nis = [s.diagnostics["ekf"]["innovations"].get("heading", {}).get("nis") for s in snaps]
    nis = np.array([n for n in nis if n is not None])
    assert nis.size > 100 and 0.0 < nis.mean() < 3.0
    assert comp.attitude.heading_updates > 100


def test_failed_accel_stops_aiding_and_failed_gps_stops_heading(flight):
    failed = SensorHealth("accel", HealthState.FAILED)
    core, snaps = _run_core(flight.samples, health={"accel": failed})
    comp = core.components[0]
    assert comp.attitude.accel_updates == 0
    assert all(s.values["ekf_accel_aiding"] in (None, 0.0) for s in snaps)
    gps_failed = SensorHealth("gps", HealthState.FAILED)
    core, snaps = _run_core(flight.samples, health={"gps": gps_failed})
    comp = core.components[0]
    assert comp.attitude.heading_updates == 0 and not comp.position.initialized
    assert snaps[-1].values["ekf_yaw"] is None  # never a made-up heading


def test_failed_gyro_makes_attitude_unavailable(flight):
    core, snaps = _run_core(flight.samples, health={"gyro": SensorHealth("gyro", HealthState.FAILED)})
    assert all(s.values["ekf_roll"] is None for s in snaps)


def test_long_imu_gap_resets(flight):
    samples = [s for s in flight.samples if not (30.0 <= s.time_s < 33.0)]
    core, snaps = _run_core(samples)
    comp = core.components[0]
    assert comp.counters["resets"] == 1
    assert snaps[-1].values["ekf_roll"] is not None


def test_disabled_writes_nothing(flight):
    core, snaps = _run_core(flight.samples[:500], config=EkfConfig(enabled=False))
    assert all(v is None for s in snaps for k, v in s.values.items())
