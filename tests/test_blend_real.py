"""The virtual heading against the best single provider on two real 2.5 Hz flights
(alfa_2hz: no airspeed, baro or magnetometer) after ``ahrs:loss@30 %``, scored from the
loss + 5 s against the recorded yaw, as benchmarks/bench_rates.py does (issue 13: "the
virtual output never worse than the best single provider on the same rows by more
than 10 %").

``alfa_no_failure__2018-09-11``: the §2.7 wind is solved 1.6 s before the loss, so
``heading_gps_wind``'s σ was never checked against the AHRS; blended by its model σ it
took all the weight (2.31° vs the EKF's 0.77°, ratio 2.99). With
``blend_checked_only`` (default) it stays out while the checked EKF is valid.
``alfa_engine__2018-10-05``: both σ checked and alike, the frozen wind 1-2 m/s off after
the loss. Weighing the two GNSS-velocity headings by their winds' σ alone
(``heading_blend_by_wind_sigma``: the rest of their error is common) brought it from 3.78°
(ratio 1.68) to 2.73° (1.22); the 10 % target is still open there (docs/estimators.md):
bounded here as a regression; the 10 % target on it is still open (docs/estimators.md).
"""

import csv
import json
import math

import numpy as np
from real_data import ALFA_2HZ_DIR, require

from companion.config import config_from_mapping


def _heading_errors(stem, out_dir, config=None):
    """(virtual, EKF) heading errors after the loss + 5 s, deg."""
    from companion.replay import replay_log

    log = require(ALFA_2HZ_DIR / f"{stem}.tlog")
    duration = json.loads((ALFA_2HZ_DIR / f"{stem}.meta.json").read_text())["duration_s"]
    loss = round(0.3 * duration, 1)
    summary = replay_log(log, out_dir, injections=[f"ahrs:loss@{loss}"], config=config)
    assert summary["component_errors"] == {}
    with open(out_dir / "estimates.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))

    def col(name):
        return np.array([float(r[name]) if r.get(name) else math.nan for r in rows])

    t = col("time_boot_s")
    after = t - t[0] >= loss + 5.0
    ref = col("ref_yaw_deg")[after]
    wrap = lambda e: (e + 180.0) % 360.0 - 180.0  # noqa: E731
    return wrap(col("heading_deg")[after] - ref), wrap(col("ekf_yaw_deg")[after] - ref)


def _rms(e):
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean(e * e)))


def test_unchecked_wind_heading_does_not_outweigh_the_ekf(tmp_path):
    virtual, ekf = _heading_errors("alfa_no_failure__2018-09-11-14-41-38", tmp_path / "on")
    assert np.isfinite(virtual).mean() > 0.95 and np.isfinite(ekf).mean() > 0.95
    # the EKF is the best single provider there (bench_rates: 0.77° vs ≥ 3.7° with the
    # course taken as the heading; 1.50° with the course-bias defaults, issue 13 fourth pass)
    assert _rms(virtual) <= 1.1 * _rms(ekf), (_rms(virtual), _rms(ekf))
    # the rules are what does it: without them the unchecked σ wins the blend and the
    # flight misses issue 13's 10 % (course as heading: 2.31° vs 0.77°, 2.99; with the
    # wind-σ weighing alone 0.89° vs 0.77°, 1.15; course-bias defaults 1.71° vs 1.50°,
    # 1.14 — the EKF's own heading is worse there, so the unchecked σ costs less)
    off = config_from_mapping({"estimators": {"blend_checked_only": False,
                                              "heading_blend_by_wind_sigma": False}})
    virtual_off, ekf_off = _heading_errors("alfa_no_failure__2018-09-11-14-41-38",
                                           tmp_path / "off", off)
    assert _rms(virtual_off) > 1.1 * _rms(ekf_off), (_rms(virtual_off), _rms(ekf_off))


def test_engine_2018_10_05_heading_regression_bound(tmp_path):
    virtual, ekf = _heading_errors("alfa_engine__2018-10-05-15-55-10", tmp_path / "on")
    # bench_rates 2026-12-17: virtual 2.73°, EKF 2.23° (ratio 1.22; 3.78° / 1.68 with the
    # plain inverse-variance blend, heading_gps_wind alone 6.0°)
    assert _rms(virtual) < 3.2 and _rms(ekf) < 2.6, (_rms(virtual), _rms(ekf))
    assert _rms(virtual) < 1.4 * _rms(ekf)
    plain = config_from_mapping({"estimators": {"heading_blend_by_wind_sigma": False}})
    virtual_plain, _ = _heading_errors("alfa_engine__2018-10-05-15-55-10", tmp_path / "plain", plain)
    assert _rms(virtual_plain) > _rms(virtual) + 0.5, (_rms(virtual_plain), _rms(virtual))


def _reblend(candidates, own):
    """The selector's blend rule re-applied to one epoch's recorded candidates
    (``frontend_providers``: value, σ used, model σ) and own σ (``frontend_own_sigma``)."""
    from companion.estimators.base import Estimate
    from companion.estimators.config import EstimatorsConfig
    from companion.estimators.selector import _common_error_weights, agree
    from companion.physics import wrap_pi

    correlated = set(EstimatorsConfig().ekf_correlated_providers)
    valid = {n: Estimate(v, s) for n, (v, s, _) in candidates.items() if n != "ahrs"}
    if "ekf" in valid:
        valid = {n: e for n, e in valid.items() if n not in correlated}
    base_name = min((e.sigma, n) for n, e in valid.items())[1]
    base = valid[base_name]
    members = [(n, e) for n, e in valid.items() if n == base_name or agree(base, e, 3.0)]
    w = _common_error_weights(members, own or {})
    return base.value + sum(w[n] * wrap_pi(e.value - base.value) for n, e in members) / sum(w.values())


def test_engine_2018_07_18_heading_blend_is_reproduced_from_its_diagnostics():
    """The per-epoch diagnostics hold all the heading blend weighed: the candidates'
    σ and the two GNSS-velocity headings' own σ reproduce the virtual heading after the
    loss (how docs/estimators.md's "tried, not adopted" blends were measured offline).
    This flight is the heading case still over issue 13's 10 % with the course-bias
    defaults (bench_rates: virtual 3.25° vs the EKF's 2.88°, 1.129)."""
    from companion.chain import SampleChain
    from companion.inject import parse_injections
    from companion.physics import wrap_pi
    from real_data import replay_tlog

    stem = "alfa_engine__2018-07-18-16-22-01"
    log = require(ALFA_2HZ_DIR / f"{stem}.tlog")
    loss = round(0.3 * json.loads((ALFA_2HZ_DIR / f"{stem}.meta.json").read_text())["duration_s"], 1)
    snaps, _ = replay_tlog(log, SampleChain(None, parse_injections([f"ahrs:loss@{loss}"])))
    t0 = snaps[0].time_s
    diffs, own_rows, ekf_own_below = [], 0, 0
    for snap in snaps:
        if snap.time_s - t0 < loss + 5.0 or snap.values.get("heading") is None:
            continue
        own = (snap.diagnostics.get("frontend_own_sigma") or {}).get("heading")
        candidates = snap.diagnostics["frontend_providers"]["heading"]
        if own:
            own_rows += 1
            ekf_own_below += own["ekf"] < own["heading_gps_wind"]
        diffs.append(abs(wrap_pi(_reblend(candidates, own) - snap.values["heading"])))
    diffs = np.degrees(diffs)
    assert len(diffs) > 200 and own_rows > 0.9 * len(diffs), (len(diffs), own_rows)
    assert np.mean(diffs < 1e-6) > 0.99, np.percentile(diffs, [50, 99, 100])
    # the EKF's circle-wind part is the smaller own σ on most rows (measured: median
    # 1.7° vs §2.7's 5.4°), so §2.7 keeps ~10-20 % of the weight
    assert ekf_own_below > 0.8 * own_rows, (ekf_own_below, own_rows)


def test_engine_2018_07_18_heading_regression_bound(tmp_path):
    virtual, ekf = _heading_errors("alfa_engine__2018-07-18-16-22-01", tmp_path / "on")
    # bench_rates 2026-12-17 (course-bias defaults): virtual 3.25°, EKF 2.88° (1.129, over
    # issue 13's 1.1: still open, docs/estimators.md "The EKF heading's own σ with the crab
    # state"); bounded here as a regression
    assert _rms(virtual) < 3.5 and _rms(ekf) < 3.1, (_rms(virtual), _rms(ekf))
    assert _rms(virtual) < 1.16 * _rms(ekf), (_rms(virtual), _rms(ekf))
