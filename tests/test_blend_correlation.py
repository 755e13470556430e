"""The blend with the providers' error correlation learned against the AHRS
(estimators/error_correlation.py, selector._correlated_weights), on its own and on the
real 10 Hz log (issue 13: "the virtual output never worse than the best single provider
on the same rows by more than 10 %")."""

import math

import numpy as np
import pytest
from real_data import ALFA_TLOG, require

from companion.core import EpochFrame, SensorCache
from companion.estimators.base import Estimate
from companion.estimators.error_correlation import ErrorCorrelation
from companion.estimators.selector import ProviderSelector

SENSORS = {"ahrs": ("ahrs",), "ekf": ("imu",), "fpa": ("baro",), "acc": ("gps",)}


def _frame(t):
    return EpochFrame(time_s=t, log_time_s=t, cache=SensorCache(), health={})


def _selector():
    return ProviderSelector({"pitch": ("ahrs", "ekf", "fpa", "acc")}, SENSORS, 1.0,
                            vote_k=3.0, blend=True)


def test_without_a_learned_correlation_the_blend_is_the_inverse_variance_mean():
    cands = {"ekf": Estimate(0.010, 0.01), "fpa": Estimate(0.030, 0.03)}
    _, plain = _selector().choose("pitch", cands, _frame(0.0))
    _, none = _selector().choose("pitch", cands, _frame(0.0), correlation=lambda names: None)
    w1, w2 = 1 / 0.01 ** 2, 1 / 0.03 ** 2
    assert plain.value == pytest.approx((w1 * 0.010 + w2 * 0.030) / (w1 + w2))
    assert none == plain


def test_a_provider_correlated_beyond_the_sigma_ratio_gets_no_weight():
    # GLS, two members: w_2 ∝ σ1² − ρ σ1 σ2 ≤ 0 once ρ ≥ σ1/σ2 (here 1/3)
    cands = {"ekf": Estimate(0.010, 0.01), "fpa": Estimate(0.030, 0.03)}
    rho = {("ekf", "fpa"): 0.4, ("fpa", "ekf"): 0.4}
    name, est = _selector().choose("pitch", cands, _frame(0.0), correlation=lambda names: rho)
    assert name == "ekf" and est.value == pytest.approx(0.010) and est.sigma == pytest.approx(0.01)
    # below the ratio it keeps a smaller weight than the independent blend gives it
    rho = {("ekf", "fpa"): 0.2, ("fpa", "ekf"): 0.2}
    _, est = _selector().choose("pitch", cands, _frame(0.0), correlation=lambda names: rho)
    cov = np.array([[1e-4, 0.2 * 3e-4], [0.2 * 3e-4, 9e-4]])
    w = np.linalg.solve(cov, np.ones(2))
    assert est.value == pytest.approx(float(w @ [0.010, 0.030] / w.sum()))
    assert est.sigma == pytest.approx(float(w.sum() ** -0.5))
    assert w[1] / w.sum() < 0.1  # independent: 1/9 / (1 + 1/9) = 0.1


def test_three_members_are_the_gls_mean_with_the_learned_covariance():
    cands = {"ekf": Estimate(0.010, 0.010), "fpa": Estimate(0.020, 0.020),
             "acc": Estimate(0.000, 0.015)}
    rho = {("ekf", "acc"): 0.3, ("acc", "ekf"): 0.3}
    _, est = _selector().choose("pitch", cands, _frame(0.0), correlation=lambda names: rho)
    s = np.array([0.010, 0.020, 0.015])
    cov = np.diag(s ** 2)
    cov[0, 2] = cov[2, 0] = 0.3 * s[0] * s[2]
    w = np.linalg.solve(cov, np.ones(3))
    assert (w > 0).all()
    assert est.value == pytest.approx(float(w @ [0.010, 0.020, 0.000] / w.sum()))


def test_negative_weights_leave_the_minimum_variance_subset_not_a_greedy_one():
    """w ≥ 0: the weights are the smallest-variance convex mean. Dropping the most
    negative member and solving again ended here with the second member alone (variance
    1.5 σ_a²) where the first alone, or with a share of the others, is ≈ σ_a²."""
    from companion.estimators.selector import _correlated_weights

    s = np.array([0.010, 0.0122, 0.0373])
    names = ("a", "b", "c")
    members = [(n, Estimate(0.0, si)) for n, si in zip(names, s)]
    pairs = {("a", "b"): 0.74, ("a", "c"): 0.43, ("b", "c"): 0.92}
    rho = {**pairs, **{(b, a): r for (a, b), r in pairs.items()}}
    w = _correlated_weights(members, {}, rho)
    cov = np.diag(s ** 2)
    for (a, b), r in pairs.items():
        i, j = names.index(a), names.index(b)
        cov[i, j] = cov[j, i] = r * s[i] * s[j]
    grid = np.linspace(0.0, 1.0, 201)  # the simplex, brute force
    best = min(float(x @ cov @ x) for u in grid for v in grid[grid <= 1.0 - u + 1e-12]
               for x in [np.array([u, v, 1.0 - u - v])])
    assert all(wi > 0.0 for wi in w.values())
    assert 1.0 / sum(w.values()) == pytest.approx(best, rel=0.01)


def test_all_positive_weights_are_the_whole_sets_gls_solve():
    """Where Σ⁻¹1 has no negative entry it is the constrained optimum too: the whole set,
    weights = the GLS solve (no subset search: with ten members it would be 1023 solves)."""
    from companion.estimators.selector import _correlated_weights

    s = np.linspace(0.01, 0.02, 10)
    names = tuple(f"p{i}" for i in range(10))
    members = [(n, Estimate(0.0, si)) for n, si in zip(names, s)]
    rho = {(a, b): 0.05 for a in names for b in names if a != b}
    w = _correlated_weights(members, {}, rho)
    cov = 0.05 * np.outer(s, s)
    np.fill_diagonal(cov, s ** 2)
    gls = np.linalg.solve(cov, np.ones(10))
    assert gls.min() > 0.0 and set(w) == set(names)
    assert [w[n] for n in names] == pytest.approx(list(gls), rel=1e-12)


def _learn(corr, rng, n, sigma_a, sigmas, rho_12):
    """Feed n epochs at 10 Hz: providers 1, 2 correlated by rho_12, 3 independent, all
    measured against a reference with its own error of σ sigma_a."""
    s1, s2, s3 = sigmas
    for k in range(n):
        a = rng.normal(0.0, sigma_a)
        z1, z3 = rng.normal(size=2)
        z2 = rho_12 * z1 + math.sqrt(1 - rho_12 ** 2) * rng.normal()
        truth = 0.05
        corr.learn(0.1 * k, "pitch", {"ekf": (truth + s1 * z1, s1), "fpa": (truth + s2 * z2, s2),
                                      "acc": (truth + s3 * z3, s3)}, truth + a)


def test_learned_correlation_is_the_providers_own_without_the_reference_error():
    rng = np.random.default_rng(3)
    corr = ErrorCorrelation(memory_s=60.0, min_learn_s=10.0)
    assert corr.rho("pitch", "ekf", "fpa") == 0.0  # nothing learned yet
    # the reference's own error (as large as the best provider's) is common to every
    # difference; measured naively it correlates even independent providers
    _learn(corr, rng, 3000, 0.01, (0.01, 0.03, 0.02), 0.5)
    naive = corr.pairs[("pitch", "ekf", "fpa")].rho()
    assert naive > 0.55
    assert corr.reference_variance("pitch") == pytest.approx(0.01 ** 2, rel=0.35)
    assert corr.rho("pitch", "ekf", "fpa") == pytest.approx(0.5, abs=0.12)
    assert corr.rho("pitch", "ekf", "acc") < 0.12
    assert corr.rho("pitch", "acc", "fpa") == corr.rho("pitch", "fpa", "acc")
    m = corr.matrix("pitch", ["ekf", "fpa"])
    assert m[("ekf", "fpa")] == m[("fpa", "ekf")] == corr.rho("pitch", "ekf", "fpa")


def test_a_short_lived_pair_does_not_set_the_reference_error():
    # a provider valid only over a few seconds (like §2.x gravity in steady phases):
    # its covariance is of other flight conditions and is left out of the σ_A² estimate
    rng = np.random.default_rng(5)
    corr = ErrorCorrelation(memory_s=60.0, min_learn_s=10.0)
    _learn(corr, rng, 600, 0.01, (0.01, 0.03, 0.02), 0.5)
    for k in range(150):  # 15 s of a fourth provider strongly anti-correlated with "ekf"
        e = rng.normal(0.0, 0.01)
        corr.learn(60.0 + 0.1 * k, "pitch", {"ekf": (e, 0.01), "grav": (-e, 0.01)}, 0.0)
    assert corr.pairs[("pitch", "ekf", "grav")].common_variance() < 0.0
    assert corr.reference_variance("pitch") > 0.5 * 0.01 ** 2


def test_a_pair_whose_provider_stopped_does_not_hold_the_reference_error():
    # a provider present for the first 40 s only (weight ≥ half the longest pair's, so
    # "the same stretch"): its pair's weight never decays, and its anti-correlated
    # covariance held σ_A² at 0 for the rest of the flight (review18)
    rng = np.random.default_rng(7)
    corr = ErrorCorrelation(memory_s=60.0, min_learn_s=10.0)
    truth, sa, (s1, s2, s3) = 0.05, 0.01, (0.01, 0.03, 0.02)
    for k in range(3400):
        a = rng.normal(0.0, sa)
        z1, z3 = rng.normal(size=2)
        z2 = 0.5 * z1 + math.sqrt(1 - 0.25) * rng.normal()
        est = {"ekf": (truth + s1 * z1, s1), "fpa": (truth + s2 * z2, s2),
               "acc": (truth + s3 * z3, s3)}
        if k < 400:
            est["grav"] = (truth - s1 * z1 - a, 0.01)
        corr.learn(0.1 * k, "pitch", est, truth + a)
    assert corr.reference_variance("pitch") == pytest.approx(sa ** 2, rel=0.5)
    assert corr.rho("pitch", "acc", "ekf") < 0.15


def _imu_span_s(path):
    """Last minus first IMU sample time of a log (s)."""
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log

    from companion.samples import ImuSample

    decoder, source, times = Decoder(), open_log(path), []
    try:
        for msg, log_time in source:
            times += [s.time_s for s in decoder.decode(msg, log_time) if isinstance(s, ImuSample)]
    finally:
        source.close()
    return max(times) - min(times)


def _after_loss_rms(log, out, loss, quantity, ekf_column, config=None):
    """(virtual, EKF) RMS of ``quantity`` against the recorded attitude from the loss + 5 s
    (deg), the real log replayed with ``ahrs:loss@loss``, as bench_rates scores it."""
    import csv

    from companion.replay import replay_log

    replay_log(log, out, injections=[f"ahrs:loss@{loss}"], config=config)
    with open(out / "estimates.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    col = lambda n: np.array([float(r[n]) if r.get(n) else math.nan for r in rows])  # noqa: E731
    t = col("time_boot_s")
    after = t - t[0] >= loss + 5.0
    ref = col(f"ref_{'yaw' if quantity == 'heading' else quantity}_deg")[after]
    wrap = lambda d: (d + 180.0) % 360.0 - 180.0  # noqa: E731
    v, e = wrap(col(f"{quantity}_deg")[after] - ref), wrap(col(ekf_column)[after] - ref)
    ok = np.isfinite(v) & np.isfinite(e)
    return math.sqrt(np.mean(v[ok] ** 2)), math.sqrt(np.mean(e[ok] ** 2))


def test_ten_hz_log_pitch_is_not_worse_than_the_ekf(tmp_path):
    """The real 10 Hz log after ``ahrs:loss@30 %``: ``pitch_fpa_aoa`` (4.5° RMS) follows the
    EKF's error (ρ 0.3 learned before the loss, 0.29 after) and kept 11.5 % weight in the
    independent blend, 1.15° against the EKF's 0.99° (1.156). With the learned correlation
    (bench_rates: 1.02°, 1.022) within the issue's 10 %; without it (``()``) the old figure."""
    from companion.config import config_from_mapping

    log = require(ALFA_TLOG)
    loss = round(0.3 * _imu_span_s(log), 1)  # as bench_rates does
    virtual, ekf = _after_loss_rms(log, tmp_path / "on", loss, "pitch", "ekf_pitch_deg")
    assert virtual <= 1.05 * ekf, (virtual, ekf)
    off = config_from_mapping({"estimators": {"blend_correlation_quantities": []}})
    virtual_off, ekf_off = _after_loss_rms(log, tmp_path / "off", loss, "pitch", "ekf_pitch_deg", off)
    assert ekf_off == pytest.approx(ekf, abs=1e-6)
    assert virtual_off > 1.1 * ekf_off  # the case the correlation removes


def test_ten_hz_log_heading_learns_the_correlation_after_the_ekf_converged(tmp_path):
    """Heading on the real 10 Hz log (EKF, §2.7, compass) with "heading" in
    ``blend_correlation_quantities`` (not the default, docs/estimators.md), the EKF's pairs
    learned only once its yaw is built from the air velocity: the virtual heading after the
    loss is the EKF's (bench_rates 3.07° / 3.07°, 1.000); without (the default) 3.16° (1.029)."""
    from companion.config import config_from_mapping

    log = require(ALFA_TLOG)
    loss = round(0.3 * _imu_span_s(log), 1)
    on = config_from_mapping({"estimators": {"blend_correlation_quantities": ["roll", "pitch", "heading"]}})
    virtual, ekf = _after_loss_rms(log, tmp_path / "on", loss, "heading", "ekf_yaw_deg", on)
    assert virtual <= 1.01 * ekf, (virtual, ekf)
    virtual_off, ekf_off = _after_loss_rms(log, tmp_path / "off", loss, "heading", "ekf_yaw_deg")
    assert ekf_off == pytest.approx(ekf, abs=1e-6)
    assert virtual_off > 1.02 * ekf_off


def test_the_ekf_heading_pairs_wait_for_its_yaw_to_converge():
    """While the EKF's yaw is not built from the air velocity its heading pairs are not
    learned (``heading_correlation_after_convergence``); the others are, and the EKF's
    once converged (or with the switch off)."""
    from companion.config import config_from_mapping
    from companion.estimators.frontend import VirtualSensorFrontend

    def learned(converged, switch=True):
        cfg = config_from_mapping({"estimators": {
            "blend_correlation_quantities": ["roll", "pitch", "heading"],
            "heading_correlation_after_convergence": switch}}).estimators
        fe = VirtualSensorFrontend(cfg)
        fe.inputs._ahrs_trusted = True  # the state an epoch with a trusted AHRS leaves
        fe._ekf_yaw_converged = converged
        rng = np.random.default_rng(3)
        for i in range(300):
            c = rng.normal(0.0, 0.05)  # an error the EKF and §2.7 share
            fe._calibrated("heading", {"ahrs": Estimate(1.0, 0.02),
                                       "ekf": Estimate(1.0 + c + rng.normal(0, 0.01), 0.05),
                                       "heading_gps_wind": Estimate(1.0 + c + rng.normal(0, 0.01), 0.05),
                                       "heading_mag": Estimate(1.0 + rng.normal(0, 0.05), 0.05)},
                           0.1 * i, Estimate(1.0, 0.02))
        return fe.error_corr

    before = learned(False)
    assert {k[1:] for k in before.pairs if k[0] == "heading"} == {("heading_gps_wind", "heading_mag")}
    assert before.rho("heading", "ekf", "heading_gps_wind") == 0.0
    for corr in (learned(True), learned(False, switch=False)):
        assert corr.rho("heading", "ekf", "heading_gps_wind") > 0.8  # the shared error
        assert corr.rho("heading", "ekf", "heading_mag") < 0.3


def test_the_two_member_form_is_the_gls_solve_also_for_a_common_error_group():
    from companion.estimators.selector import _correlated_weights, _model_covariance

    members = [("ekf", Estimate(0.10, 0.05)), ("fpa", Estimate(0.12, 0.04))]
    own = {"ekf": 0.02, "fpa": 0.03}
    for r in (0.0, 0.3, 0.6, 0.9):
        w = _correlated_weights(members, own, {("ekf", "fpa"): r, ("fpa", "ekf"): r})
        cov = _model_covariance(members, own)
        d = np.sqrt(np.diag(cov))
        cov[0, 1] = cov[1, 0] = max(cov[0, 1], r * d[0] * d[1])
        ref = np.linalg.solve(cov, np.ones(2))
        if ref.min() > 0.0:
            assert [w["ekf"], w["fpa"]] == pytest.approx(list(ref))
        else:  # the one with the negative weight is left out
            keep = int(np.argmax(ref))
            assert list(w) == [members[keep][0]]
            assert w[members[keep][0]] == pytest.approx(1.0 / cov[keep, keep])
