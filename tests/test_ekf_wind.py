"""Optional wind states of the attitude EKF (``[ekf] att_wind_states``): the GNSS
velocity as V_h·[cos ψ, sin ψ] + w, the air-relative form of eq. (18)."""

import dataclasses
import math

import numpy as np
import pytest

from companion.ekf import AttitudeEkf, EkfConfig
from companion.ekf.rotations import wrap_pi

G = 9.80665
WIND = (3.0, -4.0)  # m/s north, east: 5 m/s, a crab of up to 11.5° at 25 m/s
AIRSPEED = 25.0


def fly(config, seconds=150.0, turn_deg_s=6.0, imu_hz=50.0, gnss_hz=5.0, use_air=True):
    """A level constant-rate turn at 25 m/s airspeed in a steady wind (exact data).
    Returns heading errors against the true heading, per GNSS epoch, and the filter."""
    ekf = AttitudeEkf(config)
    ekf.initialize((0.0, 0.0, -G))
    omega = math.radians(turn_deg_s)
    dt = 1.0 / imu_hz
    every = int(round(imu_hz / gnss_hz))
    errors, track_errors = [], []
    psi0 = 0.3
    for k in range(int(seconds * imu_hz)):
        t = (k + 1) * dt
        ekf.predict((0.0, 0.0, omega), dt)
        ekf.update_accel((0.0, 0.0, -G), t)
        if k % every:
            continue
        psi = psi0 + omega * t
        vel = (AIRSPEED * math.cos(psi) + WIND[0], AIRSPEED * math.sin(psi) + WIND[1])
        track = math.atan2(vel[1], vel[0])
        if use_air:
            ekf.update_air_velocity(vel, AIRSPEED, t)
        else:
            ekf.update_heading(track, t)
        if t > seconds / 2:
            errors.append(math.degrees(wrap_pi(ekf.yaw - psi)))
            track_errors.append(math.degrees(wrap_pi(track - psi)))
    return np.array(errors), np.array(track_errors), ekf


def rms(x):
    return float(np.sqrt(np.mean(np.asarray(x) ** 2)))


def test_wind_states_learn_the_wind_and_remove_the_crab_angle():
    cfg = dataclasses.replace(EkfConfig(), att_wind_states=True)
    errors, crab, ekf = fly(cfg)
    assert np.max(np.abs(crab)) > 10.0  # the track really is 10+ degrees off the heading
    wn, we, sigma = ekf.wind_ne
    assert wn == pytest.approx(WIND[0], abs=0.3) and we == pytest.approx(WIND[1], abs=0.3)
    assert sigma < cfg.att_wind_release_m_s
    # the remaining heading error decays (A.2's loose 10° cross-track noise makes it
    # slow) and is already well below what following the track gives
    baseline, _, _ = fly(EkfConfig(), use_air=False)
    assert rms(errors) < 0.6 * rms(baseline)
    assert abs(errors[-1]) < 1.5 and abs(errors[-1]) < abs(errors[0])


def test_eq18_as_printed_carries_the_crab_angle():
    """The thesis's six states (the defaults before issue 13's fourth pass; the crab
    state of the defaults now needs the GNSS-gravity update, which this harness does
    not feed, to be told from ψ: tests/test_ekf_course_bias.py)."""
    printed = EkfConfig(att_course_bias_state=False, att_gnss_gravity_aids_yaw=False,
                        gnss_nav_lag=False, att_gnss_gravity_yaw_consider_deg=5.0)
    errors, crab, ekf = fly(printed, use_air=False)
    assert ekf.wind_ne is None and ekf.n == 6  # the thesis's six states
    assert rms(errors) > 2.5  # follows the (smoothed) track, crab and all


def test_wind_is_held_out_of_heading_until_observable():
    """Before the wind's σ is below the release value the velocity may not move ψ:
    straight flight (no turn) leaves the cross-wind unobservable, so the heading
    stays on the track (eq. 18) instead of wandering into the wind."""
    cfg = dataclasses.replace(EkfConfig(), att_wind_states=True)
    errors, crab, ekf = fly(cfg, seconds=60.0, turn_deg_s=0.0)
    assert ekf.wind_ne[2] > cfg.att_wind_release_m_s  # not observable on one leg
    assert np.max(np.abs(errors - crab)) < 0.5  # ψ = track while held


def test_real_log_with_wind_states_keeps_roll_pitch_and_heading(tmp_path):
    """The real ArduPlane log (2.5 Hz airspeed, aggressive flight) with the option on:
    every EKF column filled as often as without it, roll/pitch close to the default.
    Heading: before issue 13 the option improved it (6.18 -> 5.30 deg); with the
    GNSS-gravity aiding and full-interval integration now default it no longer does
    (6.82 -> 7.24 deg, docs/ekf.md), so only "not much worse" is asserted."""
    from companion.config import load_config
    from companion.replay import replay_log
    from real_data import ALFA_TLOG, require

    log = require(ALFA_TLOG)
    base = load_config()
    wind = dataclasses.replace(base, ekf=dataclasses.replace(base.ekf, att_wind_states=True))
    s0 = replay_log(log, tmp_path / "default", config=base)["estimators"]
    s1 = replay_log(log, tmp_path / "wind", config=wind)["estimators"]
    for axis in ("roll", "pitch", "yaw"):
        col = f"ekf_{axis}_deg"
        assert s1[col]["availability"] == pytest.approx(s0[col]["availability"], abs=0.01)
    assert s1["ekf_roll_deg"]["rms_deg"] < s0["ekf_roll_deg"]["rms_deg"] + 0.5
    assert s1["ekf_pitch_deg"]["rms_deg"] < s0["ekf_pitch_deg"]["rms_deg"] + 0.5
    assert s1["ekf_yaw_deg"]["rms_deg"] < s0["ekf_yaw_deg"]["rms_deg"] + 1.0
