"""EKF roll/pitch in turns on a simulated moderate-turbulence flight (issue 13).

Before this change the pitch error in turns followed the yaw error (≈ −δψ·tan φ):
the GNSS course carries the crab angle, which changes through a turn; the filter
took that change for a z-gyro bias (b_gz 0.01 → 0.53 °/s in a 30° turn on the
JSBSim `rate_sweep` flight) and b_gz turns into pitch in a bank (θ̇ = q cos φ − r sin φ).
With the course bias as a state (heading measurement ψ + c, c changing with the
heading turned) and the GNSS-gravity update correcting ψ, the flight below measured
EKF roll / pitch 0.60 / 0.62° at 50 Hz (main: 1.00 / 1.38°); 0.57 / 0.55° (pitch in
turns 0.93 → 0.67°) since the simulated receiver reports its real velocity noise as
speed accuracy (it reported twice that, and the tilt σ was pessimistic). Also: the
GNSS latency estimator (`gnss_lag.py`) on synthetic data with a known lag, and on the same flight
(receiver latency 0.15 s, IMU driver low-pass ≈ 10 ms)."""

import dataclasses
import math

import numpy as np
import pytest

from companion.chain import SampleChain
from companion.config import config_from_mapping
from companion.ekf.gnss_lag import GnssLagEstimator
from companion.sim import load_scenario, read_truth_csv, simulate, truth_at


#: the model measured here (the defaults since issue 13's fourth pass, set explicitly:
#: docs/ekf.md "Course bias")
COURSE_BIAS = {"att_course_bias_state": True, "att_gnss_gravity_aids_yaw": True}


@pytest.fixture(scope="module")
def sweep_run(tmp_path_factory):
    """The JSBSim rate_sweep flight (moderate turbulence, 30° and 45° turns) at 50 Hz,
    120 s, through the whole pipeline with the defaults and the pre-filter off (the
    benchmark's protocol)."""
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log

    sc = load_scenario("rate_sweep")
    sc = dataclasses.replace(sc, sensors=dataclasses.replace(
        sc.sensors, vibration=dataclasses.replace(sc.sensors.vibration, low_active_below_rpm=0.0)))
    out = tmp_path_factory.mktemp("sweep") / "sweep.tlog"
    res = simulate(sc, duration_s=120.0, seed=7, out_path=out)
    chain = SampleChain(config_from_mapping({"prefilter": {"enabled": False}, "ekf": COURSE_BIAS}))
    source, decoder = open_log(res.tlog_path), Decoder()
    rows = []
    for msg, log_time in source:
        for sample in decoder.decode(msg, log_time):
            for snap in chain.push(sample):
                v = snap.values
                sigma = (snap.diagnostics.get("ekf") or {}).get("attitude_sigma_rad")
                if v.get("ekf_roll") is not None and sigma:
                    rows.append((snap.time_s, v["ekf_roll"], v["ekf_pitch"], sigma[0], sigma[1]))
    source.close()
    ekf = next(c for c in chain.core.components if c.name == "ekf")
    t, roll, pitch, s_roll, s_pitch = (np.array(c) for c in zip(*rows))
    truth = read_truth_csv(res.truth_path)
    ref_roll = np.radians(truth_at(truth, t, "roll_deg"))
    ref_pitch = np.radians(truth_at(truth, t, "pitch_deg"))
    err = {"roll": np.degrees(roll - ref_roll), "pitch": np.degrees(pitch - ref_pitch)}
    sigma = {"roll": np.degrees(s_roll), "pitch": np.degrees(s_pitch)}
    return t - t[0], err, sigma, np.degrees(ref_roll), ekf


def _rms(x):
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x)))


def test_roll_and_pitch_within_one_degree_in_turbulent_turns(sweep_run):
    """Fails with the course taken as the heading (the defaults before issue 13's
    fourth pass, examples/ekf-course-as-heading.toml): 1.00 / 1.38°."""
    t, err, _, bank, _ = sweep_run
    after = t >= 41.0  # the benchmark's window: AHRS loss at 36 s + 5 s
    turning = after & (np.abs(bank) > 25.0)
    assert turning.sum() > 200  # both turns are in the window
    assert _rms(err["roll"][after]) < 1.0, _rms(err["roll"][after])
    assert _rms(err["pitch"][after]) < 1.0, _rms(err["pitch"][after])  # main: 1.38°
    assert _rms(err["pitch"][turning]) < 1.0, _rms(err["pitch"][turning])  # main: 1.9°, then 0.93°


def test_roll_pitch_sigma_is_never_overconfident_and_at_most_twice_the_error(sweep_run):
    """Share of errors within 1σ / 2σ and the median |error|/σ (N(0, 1): 0.68 / 0.95,
    0.67). History: main before the course bias pitch 0.41 / 0.89 pooled over the
    rates (overconfident); the simulated receiver reporting twice its velocity noise
    made it pessimistic (roll 0.86 / 1.0); reporting its noise, with the crab state
    and ψ aided: roll 0.71 / 0.98, pitch 0.66 / 1.0. With the defaults since issue
    13's fourth pass (those keys + consider 2.5° + gnss_nav_lag, which removes the
    receiver's 0.15 s from the GNSS gravity: smaller errors, same P) the σ is
    conservative in the bulk — measured roll 0.94 / 1.0, median |z| 0.43; pitch 0.80 /
    0.93, 0.41 (the tail: the next test) — because the simulated velocity noise is white: consecutive GNSS-gravity
    increments are anti-correlated and their sum telescopes, which the filter (taking
    them as white) does not credit (docs/ekf.md). On the real logs, whose velocity
    error is not white, the same filter's σ holds roll 0.72 / 0.95, pitch 0.80 / 0.99
    (bench_rates.py --only real). So the band: not overconfident (roll within 2σ
    ≥ 0.95, both within 1σ > 0.6), σ at most twice the error (a Gaussian error of σ/2
    has median |z| 0.337)."""
    t, err, sigma, _, _ = sweep_run
    ok = t > 10.0
    for axis in ("roll", "pitch"):
        z = np.abs(err[axis][ok]) / sigma[axis][ok]
        one, two, med = float(np.mean(z <= 1.0)), float(np.mean(z <= 2.0)), float(np.median(z))
        assert one > 0.6, (axis, one, two, med)  # not overconfident in the bulk
        assert med > 0.337, (axis, one, two, med)  # σ at most twice the error
        if axis == "roll":
            assert two > 0.95, (axis, one, two, med)


@pytest.mark.xfail(strict=True, reason="known (issue 13, fourth pass): in the flight's second 45° "
                   "turn (111-120 s) the pitch error is -1.1 to -1.3° against a σ of 0.53° — a yaw "
                   "error leaking into pitch (≈ δψ·tan φ) that P does not carry once ψ is confident; "
                   "0.926 of the pitch errors within 2σ (0.993 with gnss_nav_lag off)")
def test_pitch_sigma_holds_the_tails_in_steep_turns(sweep_run):
    t, err, sigma, _, _ = sweep_run
    ok = t > 10.0
    z = np.abs(err["pitch"][ok]) / sigma["pitch"][ok]
    assert float(np.mean(z <= 2.0)) > 0.93


def _lag_run(true_lag, manoeuvre, seconds=60.0, fix_hz=5.0, noise=0.0, seed=1):
    """Pairs of eq. (1) of gnss_lag: w^n from a velocity late by ``true_lag``, the
    specific force for each candidate lag in a raw frame turned by a fixed rotation.
    ``manoeuvre``: the horizontal acceleration's direction swings ±1.5 rad and its
    size 2.5-7.5 m/s² (turn reversals; 0 = straight and steady). A steady turn
    alone would not do: a uniformly turning vector shifted in time is the same
    vector rotated about the vertical, which the free rotation of eq. (2) absorbs."""
    rng = np.random.default_rng(seed)
    lags = np.arange(-0.2, 0.401, 0.05)
    est = GnssLagEstimator(lags, memory_s=60.0, min_information=9.0)
    c, s = math.cos(0.7), math.sin(0.7)
    rot = np.array([[c, -s, 0.0], [s * 0.8, c * 0.8, 0.6], [-s * 0.6, -c * 0.6, 0.8]])

    def mean_w(t0, t1):  # w^n = a^n − g^n averaged over [t0, t1]
        t = np.linspace(t0, t1, 41)
        chi = manoeuvre * 1.5 * np.sin(2.0 * math.pi * t / 25.0)
        a_h = 5.0 * (1.0 + 0.5 * manoeuvre * np.sin(2.0 * math.pi * t / 15.0))
        return np.array([np.mean(a_h * np.cos(chi)), np.mean(a_h * np.sin(chi)), -9.81])

    dt = 1.0 / fix_hz
    for i in range(1, int(seconds * fix_hz)):
        t0, t1 = (i - 1) * dt, i * dt
        w = mean_w(t0 - true_lag, t1 - true_lag) + rng.normal(0.0, noise, 3)
        f = np.array([rot @ mean_w(t0 - a, t1 - a) for a in lags])
        est.update(t1, f, w, max(noise, 0.05) ** 2, dt)
    return est


def test_lag_estimator_recovers_a_known_latency():
    for true_lag in (0.0, 0.15, -0.1):
        est = _lag_run(true_lag, 1.0, noise=0.3)
        assert est.lag_s is not None and abs(est.lag_s - true_lag) < 0.05, (true_lag, est.lag_s)


def test_lag_estimator_is_silent_without_manoeuvres():
    est = _lag_run(0.15, 0.0, noise=0.3)
    assert est.lag_s is None and est.information < 9.0


def test_lag_estimate_on_the_simulated_receiver(tmp_path):
    """JSBSim GPS latency 0.15 s; the IMU's driver low-pass (20 Hz, 2nd order) delays
    the IMU by ≈ 10 ms, so the velocity is ≈ 0.14 s behind the IMU."""
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log

    res = simulate(load_scenario("rate_sweep"), duration_s=80.0, seed=7, out_path=tmp_path / "f.tlog")
    chain = SampleChain(config_from_mapping({"prefilter": {"enabled": False},
                                             # the fixes at their stamps: with gnss_nav_lag they
                                             # are re-timed already and the residual lag is ≈ 0
                                             "ekf": {"gnss_lag_estimate": True, "gnss_nav_lag": False}}))
    source, decoder = open_log(res.tlog_path), Decoder()
    for msg, log_time in source:
        for sample in decoder.decode(msg, log_time):
            chain.push(sample)
    source.close()
    ekf = next(c for c in chain.core.components if c.name == "ekf")
    lag = ekf.attitude._gravity.lag_estimator.lag_s
    assert lag is not None and 0.10 < lag < 0.17, lag


@pytest.mark.parametrize("bad", [{"att_course_bias_p0_deg": 0.0}, {"att_course_bias_per_turn": -0.1},
                                 {"gnss_lag_step_s": 0.0}, {"gnss_lag_min_s": 0.5, "gnss_lag_max_s": 0.1}])
def test_bad_course_bias_and_lag_settings_are_refused(bad):
    from companion.ekf import EkfConfig

    with pytest.raises(ValueError):
        EkfConfig(**bad)


def test_reported_yaw_sigma_adds_no_crab_consider_term_when_the_crab_is_a_state():
    """The unestimated-crab consider term (att_yaw_consider_sigma_deg) is added to the
    reported yaw σ only while the crab is not a state; with att_course_bias_state its
    variance is in P already (docs/ekf.md "Can examples/ekf-course-bias.toml be the
    default?")."""
    from companion.ekf import EkfConfig
    from companion.ekf.synthetic import Segment, run_component, simulate_flight

    fl = simulate_flight([Segment(10.0, speed_m_s=0.0), Segment(15.0, speed_m_s=20.0),
                          Segment(15.0, turn_rate_deg_s=12.0, speed_m_s=20.0)], imu_rate_hz=50.0, seed=4)
    consider = math.radians(EkfConfig().att_yaw_consider_sigma_deg)
    for crab in (False, True):
        cfg = EkfConfig(att_course_bias_state=crab, att_gnss_gravity_aids_yaw=crab, att_wind_circle=False)
        comp = run_component(fl.samples, config=cfg).component
        assert comp.attitude.ekf.heading_initialized
        p_yaw = float(comp.attitude.ekf.P[2, 2])
        s_yaw = comp.diagnostics()["attitude_sigma_rad"][2]
        assert s_yaw ** 2 == pytest.approx(p_yaw + (0.0 if crab else consider ** 2), rel=1e-9), crab
