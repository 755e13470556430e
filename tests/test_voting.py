"""Voting among the virtual sensors' providers (paper 000 Fig. 1 extended): a biased
EKF or a biased analytical estimator is dropped within 2 s, announced once; the
σ each provider reports is calibrated on a simulated flight."""

import math

import numpy as np
import pytest

from companion.config import config_from_mapping
from companion.core import Component, Core, EpochPolicy
from companion.estimators import build_frontend
from companion.estimators.calibration import sigma_calibration
from companion.estimators.synthetic import Noise, circuit, kinematic_flight

NOISE = Noise(accel_m_s2=0.05, gyro_rad_s=0.002, gps_vel_m_s=0.1, tas_m_s=0.1, baro_m=0.1,
              mag_gauss=0.002, quantise=True)
T_LOSS, T_BIAS = 60.0, 100.0


class ConstructedEkf(Component):
    """Stands in for companion.ekf: truth + 0.3° noise, σ 0.6°, one axis biased from t_bias."""

    name = "ekf"

    def __init__(self, flight, bias_rad, axis="roll", t_bias=T_BIAS):
        self.flight, self.bias, self.axis, self.t_bias = flight, bias_rad, axis, t_bias
        self.rng = np.random.default_rng(4)

    def epoch(self, frame):
        t = frame.time_s
        noise = self.rng.normal(0.0, math.radians(0.3), 3)
        for i, axis in enumerate(("roll", "pitch", "yaw")):
            bias = self.bias if axis == self.axis and t >= self.t_bias else 0.0
            frame.values[f"ekf_{axis}"] = float(self.flight.at(axis, t)) + noise[i] + bias
        frame.diagnostics["ekf"] = {"attitude_sigma_rad": (math.radians(0.6),) * 3,
                                    "heading_initialized": True}


@pytest.fixture(scope="module")
def flight():
    return kinematic_flight(circuit(), imu_rate_hz=25.0, wind_ne=(3.0, -4.0), noise=NOISE, seed=3)


def _run(flight, components, t_loss=T_LOSS):
    from companion.samples import AttitudeSample
    core = Core(components, EpochPolicy())
    snaps = []
    for s in flight.samples:
        if isinstance(s, AttitudeSample) and s.time_s >= t_loss:
            continue  # the AHRS is lost
        snap = core.push(s)
        if snap is not None:
            snaps.append(snap)
    return snaps


def _announcements(snaps):
    return [(s.time_s, m) for s in snaps for m in s.diagnostics.get("frontend_switches", ())]


@pytest.mark.parametrize("blend", [False, True])
def test_biased_ekf_is_voted_out_within_2_s(flight, blend):
    cfg = config_from_mapping({"estimators": {"blend": blend}})
    snaps = _run(flight, [ConstructedEkf(flight, math.radians(12.0)), build_frontend(cfg)])
    t0 = 0.0  # T_LOSS, T_BIAS are autopilot times (the flight starts at 10 s)
    before = [s for s in snaps if t0 + T_LOSS + 2.0 < s.time_s < t0 + T_BIAS]
    assert all(s.labels.get("roll_source") for s in before)
    if not blend:  # by order the (good) EKF stands in for the AHRS, never voted out
        assert {s.labels["roll_source"] for s in before} == {"ekf"}
    out = [(t, m) for t, m in _announcements(snaps) if "ekf voted out" in m]
    assert out, _announcements(snaps)
    t_out, first = out[0]
    assert first.startswith("roll: ekf voted out (disagrees with "), first
    assert t0 + T_BIAS <= t_out <= t0 + T_BIAS + 2.0, (t_out - t0, out)
    # announced once per quantity it is dropped from (the EKF is one system)
    assert len({m.split(":")[0] for _, m in out}) == len(out)
    after = [s for s in snaps if s.time_s > t_out]
    assert after and all(s.labels["roll_source"] != "ekf" for s in after)
    err = [s.values["roll"] - float(flight.at("roll", s.time_s)) for s in after]
    assert math.degrees(float(np.sqrt(np.mean(np.square(err))))) < 3.0


@pytest.mark.parametrize("same_source_once", [True, False])
def test_heading_biased_ekf_is_voted_out_without_a_compass(flight, same_source_once):
    """alfa_2hz's sensor set (no compass, no air data): the GNSS-velocity headings are the
    only check on the EKF's heading. Though one measurement (``vote_same_source_once``),
    they vote a 45° biased EKF heading out within 2 s (review21a F1); as one measurement
    they take the heading only: the EKF's roll and pitch stay."""
    from dataclasses import replace

    from companion.samples import AirDataSample, MagSample

    alfa_like = replace(flight, samples=[s for s in flight.samples
                                         if not isinstance(s, (MagSample, AirDataSample))])
    t_loss, t_bias = 100.0, 125.0  # after the cross-track wind is learned and checked
    cfg = config_from_mapping({"estimators": {"vote_same_source_once": same_source_once}})
    ekf = ConstructedEkf(flight, math.radians(45.0), axis="yaw", t_bias=t_bias)
    snaps = _run(alfa_like, [ekf, build_frontend(cfg)], t_loss=t_loss)
    out = [(t, m) for t, m in _announcements(snaps) if "ekf voted out" in m]
    assert out and out[0][1].startswith("heading: ekf voted out (disagrees with "), out
    assert t_bias <= out[0][0] <= t_bias + 2.0, out
    after = [s for s in snaps if s.time_s > out[0][0] + 0.5 and s.values.get("heading") is not None]
    err = [math.remainder(s.values["heading"] - float(flight.at("yaw", s.time_s)), 2 * math.pi)
           for s in after]
    assert len(after) > 100 and math.degrees(float(np.sqrt(np.mean(np.square(err))))) < 3.0
    roll_kept = all(s.labels.get("roll_source") == "ekf" for s in after)
    assert roll_kept == same_source_once, {m for _, m in out}


@pytest.mark.parametrize("blend", [False, True])
def test_biased_analytical_estimator_is_voted_out_within_2_s(flight, blend):
    cfg = config_from_mapping({"estimators": {"blend": blend, "roll_providers": [
        "ahrs", "roll_track_rate", "ekf", "roll_yaw_rate", "roll_mag_heading_rate", "roll_gravity"]}})
    frontend = build_frontend(cfg)
    est = next(e for e in frontend.roll_estimators if e.name == "roll_track_rate")
    original = est.estimate

    def biased(x):  # a constructed fault: §2.4 off by 15° from T_BIAS
        r = original(x)
        if r is not None and x.now >= T_BIAS:
            return type(r)(r.value + math.radians(15.0), r.sigma)
        return r

    est.estimate = biased
    snaps = _run(flight, [ConstructedEkf(flight, 0.0), frontend])
    t0 = 0.0  # T_LOSS, T_BIAS are autopilot times (the flight starts at 10 s)
    before = [s for s in snaps if t0 + T_LOSS + 2.0 < s.time_s < t0 + T_BIAS]
    if not blend:  # by this order §2.4 stands in for the AHRS
        assert "roll_track_rate" in {s.labels["roll_source"] for s in before}
    out = [(t, m) for t, m in _announcements(snaps) if "roll_track_rate voted out" in m]
    assert len(out) == 1, _announcements(snaps)
    assert t0 + T_BIAS <= out[0][0] <= t0 + T_BIAS + 2.0
    after = [s for s in snaps if s.time_s > out[0][0]]
    assert all(s.labels["roll_source"] != "roll_track_rate" for s in after)
    err = [s.values["roll"] - float(flight.at("roll", s.time_s)) for s in after]
    assert math.degrees(float(np.sqrt(np.mean(np.square(err))))) < 3.0


def test_no_vote_without_a_disagreement(flight):
    snaps = _run(flight, [ConstructedEkf(flight, 0.0), build_frontend(None)])
    assert not [m for _, m in _announcements(snaps) if "ekf voted out" in m]


def test_sigma_calibration_counts():
    rng = np.random.default_rng(0)
    sigma = rng.uniform(0.5, 2.0, 20000)
    cal = sigma_calibration(rng.normal(0.0, sigma), sigma)
    assert cal["within_1sigma"] == pytest.approx(0.683, abs=0.01)
    assert cal["within_2sigma"] == pytest.approx(0.954, abs=0.01)
    assert cal["z_rms"] == pytest.approx(1.0, abs=0.02)
    assert sigma_calibration([1.0], [0.0])["n"] == 0  # no σ, no verdict
    assert sigma_calibration(2.0 * rng.normal(0.0, sigma), sigma)["within_1sigma"] < 0.45


@pytest.fixture(scope="module")
def sim_traces(tmp_path_factory):
    # a real JSBSim flight (10 Hz ArduPlane-like), the AHRS lost at 36 s
    from companion.estimators.calibration import provider_traces
    from companion.sim import simulate
    r = simulate("pattern", duration_s=120.0, seed=0,
                 out_path=tmp_path_factory.mktemp("sim") / "pattern.tlog")
    return provider_traces(r.tlog_path, ["ahrs:loss@36"])


def test_sigma_calibration_on_a_simulated_flight(sim_traces):
    from companion.estimators.calibration import calibrate_traces
    t0 = sim_traces.t[0]
    cal = calibrate_traces(sim_traces, t0 + 20.0)  # against the simulator's truth
    checked = {"roll": ("roll_track_rate", "roll_yaw_rate"),
               "pitch": ("pitch_accel", "pitch_fpa_aoa"), "heading": ("heading_gps_wind",)}
    for quantity, names in checked.items():
        for name in names:
            c = cal[quantity][name]
            assert c["n"] > 500 and c["availability"] > 0.9, (name, c)
            # honest: ≈ 0.68 / 0.95; bounds wide enough for one 120 s flight
            assert 0.4 <= c["within_1sigma"] <= 0.95 and c["within_2sigma"] >= 0.75, (name, c)
    # §2.3's model σ misses the sideslip of real turns: the in-flight scale fixes it
    c = cal["roll"]["roll_yaw_rate"]
    assert c["model_within_2sigma"] < 0.7 < c["within_2sigma"], c
