"""The receiver fixes' lateness measured against the AHRS when no GLOBAL_POSITION_INT
arrives (issue 13, companion/ekf/gnss_ahrs_lag.py): a known lag recovered on a
synthetic flight and on the JSBSim receiver, nothing on lag-free flights, and the real
10 Hz log without GLOBAL_POSITION_INT (fixes 0.12 s late against its IMU) with its
heading after the AHRS loss."""

import dataclasses
import itertools
import math

import numpy as np
import pytest

from companion.chain import SampleChain
from companion.config import config_from_mapping
from companion.ekf import EkfConfig
from companion.ekf.gnss_ahrs_lag import AhrsFixLag
from companion.samples import NAV_SOLUTION_INSTANCE, GpsSample
from companion.sim import load_scenario, simulate

G = 9.80665


def _turn_rate(t, manoeuvre):
    """Turn reversals (±0.3 rad/s over a 15 s period): a steady turn alone would not
    tell a lag from the fitted heading rotation."""
    return manoeuvre * 0.3 * np.sin(2.0 * math.pi * t / 15.0)


def _synthetic(true_lag, manoeuvre=1.0, yaw_bias_deg=0.0, seconds=90.0, imu_hz=50.0,
               att_hz=10.0, fix_hz=5.0, noise=0.05, att_until=None, seed=2, accel_noise=0.0,
               glitch=None, accepted=None):
    """A coordinated flight at 20 m/s: exact AHRS attitude (heading biased by
    ``yaw_bias_deg``), specific force f^b = C_n^b (a^n − g^n) plus white noise of
    ``accel_noise`` per axis, fixes stamped ``true_lag`` after the instant their
    velocity describes; ``glitch`` = (time, Δv_N) adds a velocity spike to the first
    fix from that time; ``accepted`` collects every lag accepted along the way."""
    rng = np.random.default_rng(seed)
    imu_rng = np.random.default_rng(100 + seed)
    speed, dt = 20.0, 0.002
    t = np.arange(0.0, seconds + 1.0, dt)
    rate = _turn_rate(t, manoeuvre)
    chi = np.cumsum(rate) * dt
    roll = np.arctan2(speed * rate, G)
    vn, ve = speed * np.cos(chi), speed * np.sin(chi)
    an, ae = -speed * rate * np.sin(chi), speed * rate * np.cos(chi)
    est = AhrsFixLag.from_config(EkfConfig())
    events = []
    for k in range(0, t.size, int(round(1.0 / (imu_hz * dt)))):
        c, s, cr, sr = math.cos(chi[k]), math.sin(chi[k]), math.cos(roll[k]), math.sin(roll[k])
        a_n = np.array([an[k], ae[k], -G])                    # a^n − g^n, NED
        level = np.array([c * a_n[0] + s * a_n[1], -s * a_n[0] + c * a_n[1], a_n[2]])
        f_b = np.array((level[0], cr * level[1] + sr * level[2], -sr * level[1] + cr * level[2]))
        events.append((t[k], 0, tuple(f_b + imu_rng.normal(0.0, accel_noise, 3))))
    for k in range(0, t.size, int(round(1.0 / (att_hz * dt)))):
        if att_until is None or t[k] <= att_until:
            events.append((t[k], 1, (roll[k], 0.0, (chi[k] + math.radians(yaw_bias_deg)) % (2 * math.pi))))
    for k in range(int(round(1.0 / (fix_hz * dt))), t.size, int(round(1.0 / (fix_hz * dt)))):
        stamp = t[k] + true_lag
        if stamp <= seconds:
            events.append((stamp, 2, (vn[k] + rng.normal(0.0, noise), ve[k] + rng.normal(0.0, noise))))
    for time_s, kind, data in sorted(events, key=lambda e: (e[0], e[1])):
        if kind == 0:
            est.add_imu(time_s, data)
        elif kind == 1:
            est.add_attitude(time_s, *data)
        else:
            spike = 0.0
            if glitch is not None and glitch[0] <= time_s:
                spike, glitch = glitch[1], None
            est.add_fix(time_s, data[0] + spike, data[1], noise)
            if accepted is not None and est.lag_s is not None:
                accepted.append((time_s, est.pairs, est.lag_s))
    return est


@pytest.mark.parametrize("true_lag", [0.1, 0.15, 0.3])
def test_a_known_fix_lag_is_recovered(true_lag):
    est = _synthetic(true_lag)
    assert est.lag_s is not None and abs(est.lag_s - true_lag) < 0.015, (true_lag, est.lag_s)
    assert est.information > 25.0


def test_a_biased_ahrs_heading_is_fitted_not_taken_for_a_lag():
    """A 6° AHRS heading bias turns the rotated specific force like a lag would in a
    turn; the fitted rotation takes it (the lag stays right, the offset is reported)."""
    est = _synthetic(0.15, yaw_bias_deg=6.0)
    assert est.lag_s is not None and abs(est.lag_s - 0.15) < 0.015, est.lag_s
    assert abs(math.degrees(est.heading_offset_rad()) + 6.0) < 0.5


@pytest.mark.parametrize("case", [dict(true_lag=0.0), dict(true_lag=0.0, yaw_bias_deg=6.0),
                                  dict(true_lag=0.15, manoeuvre=0.0)])
def test_no_lag_is_accepted_on_lag_free_or_straight_flight(case):
    est = _synthetic(**case)
    if case.get("manoeuvre") == 0.0:  # straight and level: every pair is quiet
        assert est.quiet > 300 and est.pairs == 0, (est.quiet, est.pairs)
    else:
        assert est.pairs > 300 and est.outliers == 0, (est.pairs, est.outliers)
    assert est.lag_s is None and est.information < 25.0, (est.lag_s, est.information)


def test_the_estimate_freezes_when_the_ahrs_stops():
    est = _synthetic(0.15, att_until=60.0)
    frozen = _synthetic(0.15, seconds=60.0)
    assert est.pairs == pytest.approx(frozen.pairs, abs=2)
    assert est.lag_s == pytest.approx(frozen.lag_s, abs=1e-3)


def test_a_failed_ahrs_is_not_a_reference():
    est = AhrsFixLag.from_config(EkfConfig())
    est.ahrs_usable = False
    for i in range(200):
        t = 0.1 * i
        est.add_imu(t, (0.0, 0.0, -G))
        est.add_attitude(t, 0.0, 0.0, 0.0)
        est.add_fix(t, 20.0, 0.0, None)
    assert est.pairs == 0 and est.lag_s is None


def test_bad_threshold_is_refused():
    with pytest.raises(ValueError):
        EkfConfig(gnss_ahrs_lag_min_information=0.0)
    with pytest.raises(ValueError):
        EkfConfig(gnss_ahrs_lag_min_pairs=0.5)


def test_one_velocity_spike_is_rejected_not_fatal():
    """review20b F1: one fix +5 m/s (its two pairs) inflated J_min for the whole flight
    and switched the lag off; it is now rejected as an outlier and the lag stays."""
    clean = _synthetic(0.15, seconds=120.0)
    est = _synthetic(0.15, seconds=120.0, glitch=(20.0, 5.0))
    assert est.outliers == 2 and clean.outliers == 0, (est.outliers, clean.outliers)
    assert est.lag_s is not None and abs(est.lag_s - clean.lag_s) < 2e-3, (est.lag_s, clean.lag_s)
    assert est.information == pytest.approx(clean.information, rel=0.05)


@pytest.mark.parametrize("rates", [(2.5, 2.5, 1.0), (10.0, 10.0, 5.0)])
def test_too_few_pairs_accept_nothing(rates):
    """review20b F2a: a lag was accepted on one pair and frozen by an early AHRS loss;
    below gnss_ahrs_lag_min_pairs effective pairs nothing is, even with a true lag."""
    for seed, accel_noise, true_lag in itertools.product(range(6), (0.0, 0.3), (0.0, 0.15)):
        est = _synthetic(true_lag, seconds=60.0, imu_hz=rates[0], att_hz=rates[1],
                         fix_hz=rates[2], noise=0.1, seed=seed, att_until=3.0, accel_noise=accel_noise)
        assert est.n_eff < 30.0 and est.lag_s is None, (seed, est.n_eff, est.lag_s)


@pytest.mark.parametrize("imu_hz, seed", [(10.0, 0), (10.0, 1), (10.0, 3), (50.0, 0)])
def test_accelerometer_noise_does_not_pose_as_a_lag_in_lag_free_turns(imu_hz, seed):
    """review20b F2b: with 1 m/s² accelerometer noise the interpolated window ends made
    off-grid candidates look better (S_ff's noise power depends on L): a lag-free
    receiver was given 0.045 s. Now never accepted along 450 s of reversal turns
    (these seeds and rates accepted one with the raw S_ff)."""
    accepted = []
    est = _synthetic(0.0, seconds=450.0, imu_hz=imu_hz, att_hz=10.0, fix_hz=5.0, noise=0.1,
                     seed=seed, accel_noise=1.0, accepted=accepted)
    assert not accepted, accepted[:3]
    assert est.pairs > 1500
    assert est.accel_noise_var() == pytest.approx(1.0, rel=0.25)  # σ_f from the IMU itself


def test_a_lag_is_still_found_through_accelerometer_noise():
    est = _synthetic(0.15, seconds=300.0, imu_hz=50.0, accel_noise=1.0)
    assert est.lag_s is not None and abs(est.lag_s - 0.15) < 0.02, est.lag_s


@pytest.mark.parametrize("imu_hz, fix_hz, vibration", [(10.0, 5.0, 1.0), (50.0, 5.0, 2.0),
                                                       (2.5, 1.0, 0.3)])
def test_hover_or_ground_with_vibration_accepts_no_lag(imu_hz, fix_hz, vibration):
    """review20b F2b: still on the ground / hovering (no true motion, level, AHRS
    there) with vibration and GNSS velocity noise a lag was accepted in every run."""
    rng = np.random.default_rng(5)
    est = AhrsFixLag.from_config(EkfConfig())
    seconds, accepted = 600.0, []
    events = [(t, 0) for t in np.arange(0.0, seconds, 1.0 / imu_hz)]
    events += [(t, 1) for t in np.arange(0.0, seconds, 0.1)]
    events += [(t, 2) for t in np.arange(1.0 / fix_hz, seconds, 1.0 / fix_hz)]
    for time_s, kind in sorted(events):
        if kind == 0:
            est.add_imu(time_s, tuple(rng.normal(0.0, vibration, 3) + (0.0, 0.0, -G)))
        elif kind == 1:
            est.add_attitude(time_s, 0.0, 0.0, 0.0)
        else:
            est.add_fix(time_s, rng.normal(0.0, 0.1), rng.normal(0.0, 0.1), 0.1)
            if est.lag_s is not None:
                accepted.append((time_s, est.lag_s))
    assert not accepted, accepted[:3]
    assert est.quiet > 0.9 * seconds * fix_hz, est.quiet


def test_the_noise_power_of_an_interpolated_window_mean_is_derived_right():
    """Σc² of _interpolation_gain against a Monte-Carlo of the very read-out the
    estimator uses (trapezoidal cumulative integral, linear interpolation at the ends)."""
    from companion.ekf.gnss_ahrs_lag import _interpolation_gain

    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.05, 0.15, 30))
    lo, hi = np.array([t[3] + 0.031, t[5], t[2] + 0.07]), np.array([t[9] + 0.012, t[20], t[4] + 0.01])
    noise = rng.normal(size=(4000, t.size))
    cum = np.concatenate((np.zeros((noise.shape[0], 1)),
                          np.cumsum(0.5 * (noise[:, 1:] + noise[:, :-1]) * np.diff(t), axis=1)), axis=1)
    for a, b, gain in zip(lo, hi, _interpolation_gain(t, lo, hi)):
        read = np.array([np.interp(b, t, row) - np.interp(a, t, row) for row in cum])
        assert np.var(read) == pytest.approx(gain, rel=0.08), (a, b)


def _sim_chain_without_nav(tmp_path, latency_s):
    """JSBSim rate_sweep (80 s, ATTITUDE present), its GLOBAL_POSITION_INT dropped,
    through the whole pipeline with the defaults; the EKF's lateness estimators."""
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log

    sc = load_scenario("rate_sweep")
    sc = dataclasses.replace(sc, sensors=dataclasses.replace(
        sc.sensors, gps=dataclasses.replace(sc.sensors.gps, latency_s=latency_s)))
    res = simulate(sc, duration_s=80.0, seed=7, out_path=tmp_path / "f.tlog")
    chain = SampleChain(config_from_mapping({"prefilter": {"enabled": False}}))
    source, decoder = open_log(res.tlog_path), Decoder()
    for msg, log_time in source:
        for sample in decoder.decode(msg, log_time):
            if not (isinstance(sample, GpsSample) and sample.instance == NAV_SOLUTION_INSTANCE):
                chain.push(sample)
    source.close()
    return next(c for c in chain.core.components if c.name == "ekf").fix_lag


def test_the_simulated_receivers_lag_is_found_without_global_position_int(tmp_path):
    """JSBSim GPS latency 0.15 s; the IMU's driver low-pass delays the IMU by ≈ 10 ms."""
    lag = _sim_chain_without_nav(tmp_path, 0.15)
    assert lag.nav is not None and lag.nav.lag_s is None  # nothing to measure against
    assert lag.ahrs is not None and lag.lag_s is not None and 0.11 < lag.lag_s < 0.17, lag.lag_s


def test_a_lag_free_simulated_receiver_gets_no_lag(tmp_path):
    lag = _sim_chain_without_nav(tmp_path, 0.0)
    assert lag.ahrs is not None and lag.ahrs.pairs > 200 and lag.lag_s is None, lag.ahrs.information


def _heading_rms_after_loss_deg(path, reference):
    """Virtual heading RMS against the recorded ATTITUDE yaw from the AHRS loss at 30 %
    of the IMU span + 5 s (as bench_robust scores it), and the EKF's lateness estimator."""
    from companion.config import load_config
    from companion.inject import parse_injections
    from companion.samples import ImuSample
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log
    from real_data import replay_tlog

    source, decoder, imu = open_log(path), Decoder(), []
    for msg, log_time in source:
        imu += [s.time_s for s in decoder.decode(msg, log_time) if isinstance(s, ImuSample)]
    source.close()
    loss = round(0.3 * (max(imu) - min(imu)), 1)
    chain = SampleChain(load_config(), parse_injections([f"ahrs:loss@{loss}"]))
    snaps, _ = replay_tlog(path, chain)
    t_ref, yaw_ref = reference
    rows = [s for s in snaps if s.time_s - snaps[0].time_s >= loss + 5.0 and t_ref[0] <= s.time_s <= t_ref[-1]]
    err = [math.remainder(s.values["heading"] - float(np.interp(s.time_s, t_ref, yaw_ref)), 2 * math.pi)
           for s in rows if s.values.get("heading") is not None]
    assert len(err) > 0.95 * len(rows)
    ekf = next(c for c in chain.core.components if c.name == "ekf")
    return math.degrees(math.sqrt(sum(e * e for e in err) / len(err))), ekf.fix_lag


def test_real_10hz_log_without_global_position_int(tmp_path):
    """The real 10 Hz tlog's GPS_RAW_INT is 0.16 s late against GLOBAL_POSITION_INT; with
    that message removed the fixes were fused at their stamps and the virtual heading
    after the AHRS loss was 9.02° RMS (bench_robust, before gnss_ahrs_lag). Measured
    against the AHRS the fixes are 0.12 s late relative to the IMU (frozen at the loss,
    40 s in); fused with that, 5.32° (gpi20b; 5.34° before the hardening)."""
    from companion.testing import perturb as P
    from real_data import ALFA_TLOG, require

    frames = P.read_frames(require(ALFA_TLOG))
    att = sorted((f.msg.time_boot_ms * 1e-3, f.msg.yaw) for f in frames if f.kind == "ATTITUDE")
    t_ref, yaw_ref = np.array(att).T
    path = P.write_tlog(P.removed(frames, ["GLOBAL_POSITION_INT"]), tmp_path / "no_gpi.tlog")
    heading, lag = _heading_rms_after_loss_deg(path, (t_ref, np.unwrap(yaw_ref)))
    assert lag.nav is not None and lag.nav.lag_s is None
    assert lag.ahrs is not None and 0.08 < lag.lag_s < 0.13, lag.lag_s
    assert heading < 6.0, heading
    counts = lag.ahrs_diagnostics()
    assert counts["pairs"] > 150 and counts["outliers"] <= 2 and counts["z"] >= 3.0, counts


def test_only_the_primary_attitude_and_no_navigation_solution_feed_it():
    """AHRS2/AHRS3 are other estimators (not the reference); the first
    GLOBAL_POSITION_INT switches the AHRS estimate off (gnss_nav_lag measures)."""
    from companion.ekf.fix_lateness import FixLateness
    from companion.samples import AttitudeSample

    lateness = FixLateness(EkfConfig())
    lateness.add_imu(0.0, (0.0, 0.0, -G))
    lateness.add_attitude(AttitudeSample(0.0, 0.0, 0.1, 0.0, 0.0, source="AHRS2"))
    assert len(lateness.ahrs._att) == 0
    lateness.add_attitude(AttitudeSample(0.1, 0.1, 0.1, 0.0, 0.0, source="ATTITUDE"))
    assert len(lateness.ahrs._att) == 1
    assert lateness.ahrs_diagnostics()["pairs"] == 0
    lateness.add_nav(GpsSample(0.2, 0.2, 3, vel_ned_m_s=(20.0, 0.0, 0.0), instance=NAV_SOLUTION_INSTANCE))
    assert lateness.ahrs is None and lateness.ahrs_diagnostics() is None


def test_bad_input_and_a_clock_restart_do_not_stall_it():
    """NaN attitude/fixes are skipped; after the clock goes back (a reboot) the new
    fixes are scored again, not held behind the old ones."""
    est = AhrsFixLag.from_config(EkfConfig())
    est.add_attitude(math.nan, 0.0, 0.0, 0.0)
    est.add_fix(1.0, math.nan, 0.0, None)
    for base in (100.0, 5.0):  # the second run after the clock went back
        for i in range(60):
            t = base + 0.1 * i
            est.add_imu(t, (0.0, 0.0, -G))
            est.add_attitude(t, 0.0, 0.0, 0.0)
            if i % 2 == 0:
                est.add_fix(t + 0.05, 20.0, 0.0, None)
        if base == 100.0:
            est.add_fix(200.0, 20.0, 0.0, None)  # not covered yet: waits for the AHRS
            before = est.pairs + est.quiet  # level and still: quiet pairs
    assert before > 10 and est.pairs + est.quiet > before + 10
