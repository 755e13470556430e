"""The airspeed-drift probe measures what it says: its ramp GLR and its heading-free
wind (benchmarks/bench_airspeed_drift.py), on synthetic data with a known answer."""

import math

import numpy as np

from benchmarks.bench_airspeed_drift import figures, fit_ar1, glr, heading_free


def _ar1(n, phi, sd, seed):
    rng = np.random.default_rng(seed)
    x = np.zeros(n)
    for i in range(1, n):
        x[i] = phi * x[i - 1] + rng.normal(0.0, sd)
    return x


def test_glr_sees_a_ramp_and_not_the_noise_it_was_fitted_on():
    clean = [_ar1(600, 0.95, 0.15, s) for s in range(4)]
    phi, q = fit_ar1(clean)
    assert abs(phi - 0.95) < 0.03 and abs(math.sqrt(q) - 0.15) < 0.02
    quiet = max(glr(x, phi, q).max() for x in clean)
    ramped = _ar1(120, 0.95, 0.15, 9)
    ramped[60:] += 0.3 * np.arange(60)  # 0.3 m/s per 1 s sample
    stat = glr(ramped, phi, q)
    assert quiet < 5.5
    assert stat[70] > 2.0 * quiet  # 10 s after the onset
    assert stat[55] < 4.5  # not before it


def _circling(pitot_offset=0.0, turns=3):
    """A 50 m/s aircraft circling at 0.1 rad/s in a steady 5 m/s north wind, 10 Hz:
    rows as ``record`` returns them."""
    t = np.arange(0.0, turns * 2 * math.pi / 0.1, 0.1)
    psi = 0.1 * t
    vn, ve = 50.0 * np.cos(psi) + 5.0, 50.0 * np.sin(psi)
    tas = np.full_like(t, 50.0 + pitot_offset)
    zeros = np.zeros_like(t)
    # the AHRS yaw is 0.05 rad off: the heading-free wind must not need it
    return np.column_stack([t, t, tas, t, vn, ve, zeros, psi + 0.05, zeros])


def test_heading_free_wind_converges_without_the_heading():
    rows = _circling()
    r = heading_free(rows)
    # started from the 0.05 rad heading error (2.5 m/s of wind across), learned away
    # while turning: below 0.1 m/s in the third turn
    assert np.abs(r[rows[:, 0] < 20.0]).mean() > 1.0
    assert np.abs(r[t_after(rows, 126.0)]).max() < 0.1


def test_heading_free_wind_leaves_a_pitot_offset_visible_while_turning():
    # an offset cannot be a wind: in a turn the wind's projection rotates, the
    # offset does not, so a residual of about the offset's size remains
    rows = _circling(pitot_offset=2.0)
    r = heading_free(rows)
    assert 1.5 < np.abs(r[t_after(rows, 126.0)]).mean() < 2.5


def t_after(rows, t0):
    return rows[:, 0] >= t0


def test_figures_report_the_drifts_10_s_change():
    t = np.arange(0.0, 200.0, 0.1)
    x = np.where(t > 100.0, 0.3 * (t - 100.0), 0.0)
    f = figures(t, x, onset=100.0)
    assert f["max_abs_m_s"] == 0.0 and f["max_10s_change_m_s"] == 0.0
    assert abs(f["at_onset_plus_10s_m_s"] - 3.0) < 0.01
