"""Issue 15 (front20): the frontend's cheaper forms give the numbers and decisions of the
forms they replaced (the former code, where it is gone, kept here as the reference).

* compass headings levelled and differentiated as one batch at the epoch
  (``InputBuilder.level_pending_compass``: :func:`~companion.physics.tilt_compensated_headings`
  + :meth:`~companion.estimators.signals.WindowDerivative.extend`) = each sample
  levelled (:func:`~companion.physics.tilt_compensated_heading`) and added on arrival;
* a quantity's σ scales and checked names in one pass
  (``SigmaCalibrator.scaled_checked``) = ``scaled`` then ``checked``;
* the vote's shortcut (``selector._all_agree``) = every pair tested;
* §2.2's two-parameter RLS written out = the generic sums;
* the error correlation from per-provider products (``_PairMoments.step``) = the
  per-pair update.
"""

import math
import random

import pytest

from companion.estimators import inputs as inputs_module
from companion.estimators.base import Estimate
from companion.estimators.signals import WindowDerivative
from companion.estimators.synthetic import Noise, circuit, kinematic_flight, run_pipeline
from companion.physics import tilt_compensated_heading, tilt_compensated_headings


def _fields(rng, n):
    out = []
    for i in range(n):
        if i % 17 == 5:
            out.append((0.0, 0.0, 0.0))  # no horizontal part: left out / None
        elif i % 23 == 7:
            out.append((float("nan"), 0.1, 0.2))
        else:
            out.append(tuple(rng.uniform(-0.6, 0.6) for _ in range(3)))
    return out


def test_batch_headings_are_the_single_headings():
    rng = random.Random(1)
    for _ in range(50):
        roll, pitch = rng.uniform(-1.2, 1.2), rng.uniform(-0.6, 0.6)
        samples = [(0.02 * i, f) for i, f in enumerate(_fields(rng, 40))]
        single = [(t, h) for t, f in samples
                  if (h := tilt_compensated_heading(f, roll, pitch)) is not None]
        batch = tilt_compensated_headings(samples, roll, pitch)
        assert len(batch) == len(single) and len(batch) < len(samples)
        for (t1, h1), (t2, h2) in zip(batch, single):
            assert t1 == t2
            assert h1 == h2 or (math.isnan(h1) and math.isnan(h2))


def _window_state(w: WindowDerivative):
    return (list(w._t), list(w._y), w._last_raw, w.rejected, w.rate(w._t[-1] if w._t else 0.0))


@pytest.mark.parametrize("angle", [True, False])
def test_window_extend_is_add_in_turn(angle):
    rng = random.Random(2 if angle else 3)
    a = WindowDerivative(1.5, 1, angle=angle)
    b = WindowDerivative(1.5, 1, angle=angle)
    t, checked = 0.0, 0
    for _ in range(400):
        batch = []
        for _ in range(rng.randint(0, 8)):
            r = rng.random()
            if r < 0.01:
                t += 2.0  # a gap: reset
            elif r < 0.02:
                t -= 3.0  # time jumped back: reset
            elif r < 0.06:
                pass  # duplicate time: rejected
            else:
                t += rng.uniform(0.005, 0.05)
            y = float("nan") if rng.random() < 0.03 else rng.uniform(0.0, 2.0 * math.pi)
            batch.append((t, y))
        for ti, yi in batch:
            a.add(ti, yi)
        b.extend(batch)
        sa, sb = _window_state(a), _window_state(b)
        assert sa == sb
        checked += sa[4] is not None
    assert checked > 100  # the fits themselves were compared, not only empty windows


def _former_on_arrival(self):
    """The former per-sample code: each compass sample levelled and added on arrival
    (with ``MAX_MAG_PENDING = 1`` the pending list holds just that sample)."""
    roll, pitch = self._level_att
    for t, field in self._mag_pending:
        psi = tilt_compensated_heading(field, roll, pitch)
        if psi is not None:
            self.d_mag.add(t, psi)
    self._mag_pending.clear()


def _run(samples, monkeypatch, former):
    with monkeypatch.context() as m:
        if former:
            m.setattr(inputs_module, "MAX_MAG_PENDING", 1)
            m.setattr(inputs_module.InputBuilder, "level_pending_compass", _former_on_arrival)
        return run_pipeline(samples, drop=[("ahrs", 50.0)])


@pytest.mark.parametrize("mag_unusable", [False, True])
def test_mag_batch_gives_the_per_sample_outputs(monkeypatch, mag_unusable):
    """A 50 Hz compass over a whole flight, AHRS lost mid-way (the compass is then
    levelled with the analytical, low-passed attitude): every output of every epoch as
    with each sample levelled and differentiated on arrival (the former code).
    ``mag_unusable``: the compass is not ``frame.usable`` for 40-60 s, so no epoch reads
    the heading rate and only ``after_epoch`` levels the pending samples before the
    levelling attitude moves on (review20a F2)."""
    if mag_unusable:
        from companion import core as core_module

        usable = core_module.EpochFrame.usable
        monkeypatch.setattr(core_module.EpochFrame, "usable", lambda self, sensor: (
            False if sensor == "mag" and 40.0 < self.time_s < 60.0 else usable(self, sensor)))
    flight = kinematic_flight(circuit(), imu_rate_hz=50.0, wind_ne=(3.0, -4.0),
                              noise=Noise(accel_m_s2=0.05, gyro_rad_s=0.002, mag_gauss=0.003,
                                          gps_vel_m_s=0.1, tas_m_s=0.2), seed=4)
    core_a, per_sample = _run(flight.samples, monkeypatch, former=True)
    core_b, batched = _run(flight.samples, monkeypatch, former=False)
    assert len(per_sample) == len(batched) > 1000
    rates = 0
    for sa, sb in zip(per_sample, batched):
        assert sa.time_s == sb.time_s
        assert sa.labels == sb.labels
        for key, va in sa.values.items():
            vb = sb.values[key]
            assert va == vb or (va != va and vb != vb), (sa.time_s, key, va, vb)
        rates += sa.values.get("roll_mag_heading_rate") is not None
    assert rates > 100  # §2.5's compass-rate roll (d_mag's reader) ran on both paths
    fa, fb = core_a.components[0], core_b.components[0]
    assert fa.inputs.bad_samples == fb.inputs.bad_samples
    assert fa.inputs.d_mag.rejected == fb.inputs.d_mag.rejected


def _adversarial_compass(samples, seed):
    """review20a's stream: duplicated and back-stepped times, NaN/inf/malformed fields,
    time jumps back past the window's gap, 12-sample bursts between epochs, and a second
    compass from 20 s."""
    from dataclasses import replace

    from companion.samples import MagSample

    rng = random.Random(seed)
    out, held = [], []
    for s in samples:
        if isinstance(s, MagSample):
            r = rng.random()
            if r < 0.05:
                out += [s, replace(s)]
                continue
            if r < 0.08:
                s = replace(s, time_s=s.time_s - 0.05)
            elif r < 0.10:
                s = replace(s, field_gauss=(math.nan, s.field_gauss[1], s.field_gauss[2]))
            elif r < 0.105:
                s = replace(s, field_gauss=(math.inf, 0.0, 0.0))
            elif r < 0.107:
                s = replace(s, field_gauss=("x", 0.1, 0.2))
            elif r < 0.11:
                s = replace(s, time_s=s.time_s - 3.0)
            if 30.0 < s.time_s < 40.0:
                held.append(s)
                if len(held) >= 12:
                    out += held
                    held = []
                continue
            if s.time_s > 20.0:  # a second compass, calibrated later
                out.append(replace(s, instance=1, field_gauss=tuple(
                    f * 1.02 if isinstance(f, float) else f for f in s.field_gauss)))
        out.append(s)
    return out + held


def _both_paths(monkeypatch, mag_gauss, seed, compass_stream):
    """A 50 Hz circuit whose compass samples ``compass_stream(samples, seed)`` rewrites,
    run per sample (the former code) and batched: (core, snapshots) of each."""
    flight = kinematic_flight(circuit(), imu_rate_hz=50.0, wind_ne=(3.0, -4.0),
                              noise=Noise(accel_m_s2=0.05, gyro_rad_s=0.002, mag_gauss=mag_gauss,
                                          gps_vel_m_s=0.1, tas_m_s=0.2), seed=seed)
    samples = compass_stream(flight.samples, seed)
    return (*_run(samples, monkeypatch, former=True), *_run(samples, monkeypatch, former=False))


def _assert_same_snapshots(per_sample, batched) -> int:
    """Every label and value of every epoch equal (NaN = NaN); returns the number of
    epochs with §2.5's compass-rate roll, so a caller can check ``d_mag`` was read."""
    assert len(per_sample) == len(batched) > 1000
    rates = 0
    for sa, sb in zip(per_sample, batched):
        assert sa.labels == sb.labels
        assert sa.values.keys() == sb.values.keys()
        for key, va in sa.values.items():
            vb = sb.values[key]
            assert va == vb or (va != va and vb != vb), (sa.time_s, key, va, vb)
        rates += sa.values.get("roll_mag_heading_rate") is not None
    return rates


def test_mag_batch_on_an_adversarial_compass_stream(monkeypatch):
    """The batched compass equals the per-sample one on a hostile stream, including the
    flush before the calibration step resets the heading window (review20a F2: this test
    fails without it). The flush before a compass switch is not proven by it (with that
    one removed the outputs here are still the same): ``test_mag_batch_across_a_compass_switch``
    is the one that fails without it."""
    core_a, per_sample, core_b, batched = _both_paths(monkeypatch, 0.003, 2, _adversarial_compass)
    _assert_same_snapshots(per_sample, batched)
    fa, fb = core_a.components[0].inputs, core_b.components[0].inputs
    assert fa.bad_samples == fb.bad_samples > 0  # the malformed fields were counted
    assert fa._mag_key == fb._mag_key


def test_scaled_checked_is_scaled_then_checked():
    """The σ scales and the checked names of a quantity in one pass = ``scaled`` then
    ``checked`` (the former two passes), on two calibrators fed the same epochs."""
    from companion.estimators.sigma_scale import SigmaCalibrator

    rng = random.Random(6)
    one, two = SigmaCalibrator(20.0, 3.0), SigmaCalibrator(20.0, 3.0)
    names = ("ahrs", "ekf", "a", "b", "c")
    keys = {n: f"roll:{n}" for n in names}
    learned = 0
    for i in range(600):
        t = 0.1 * i + (0.3 if i % 97 == 0 else 0.0)
        cands = {n: (None if rng.random() < 0.2 else Estimate(rng.gauss(0.0, 0.1), rng.uniform(0.0, 0.05)))
                 for n in names}
        ref = None if i > 400 or rng.random() < 0.1 else rng.gauss(0.0, 0.02)
        expected = one.scaled(t, cands, keys, ref, True)
        expected_checked = one.checked(cands, keys)
        got, got_checked = two.scaled_checked(t, cands, keys, ref, True)
        assert list(got.items()) == list(expected.items())
        assert got_checked == expected_checked
        learned += len(got_checked) > 1
    assert learned > 300  # names checked after learning, and the scales frozen after 400


def test_all_agree_only_when_every_pair_agrees():
    """``selector._all_agree`` (the vote's shortcut) is True only where every pair test
    agrees, near the threshold and across ±π included, and True on most agreeing sets."""
    from companion.estimators.selector import _all_agree, agree

    rng = random.Random(7)
    hits = pairs_agreeing = 0
    for angle in (True, False):
        for i in range(4000):
            base = rng.choice([math.pi, -math.pi, 0.0, 1.0]) if angle else rng.uniform(0.0, 40.0)
            sigmas = [rng.uniform(0.005, 0.05) for _ in range(rng.randint(1, 7))]
            # near the bounds: k√2σ = 4.2426σ (pair, equal σ), kσ·(1/√2)·2 the intervals'
            spread = rng.choice([0.5, 2.0, 4.0, 4.2426, 4.25, 6.0, 10.0]) * min(sigmas)
            valid = {f"p{j}": Estimate(base + rng.uniform(0.0, spread), s)
                     for j, s in enumerate(sigmas)}
            if i % 500 == 3:
                valid["p0"] = Estimate(float("nan"), 0.01)
            every = all(agree(valid[a], valid[b], 3.0, angle)
                        for a in valid for b in valid if a != b)
            pairs_agreeing += every
            if _all_agree(valid, 3.0, angle):
                hits += 1
                assert every, valid
    assert hits > 0.5 * pairs_agreeing


def test_vote_shortcut_gives_the_pair_tests_outputs(monkeypatch):
    """A flight with the AHRS lost (votes, blends, switches): every output, label and
    switch announcement as with every pair tested (the shortcut off)."""
    from companion.estimators import selector as selector_module

    flight = kinematic_flight(circuit(), imu_rate_hz=25.0, wind_ne=(3.0, -4.0),
                              noise=Noise(accel_m_s2=0.2, gyro_rad_s=0.01, mag_gauss=0.01,
                                          gps_vel_m_s=0.3, tas_m_s=0.5, baro_m=0.5), seed=8)
    runs = []
    for shortcut in (False, True):
        with monkeypatch.context() as m:
            if not shortcut:
                m.setattr(selector_module, "_all_agree", lambda valid, k, angle: False)
            core, snaps = run_pipeline(flight.samples, drop=[("ahrs", 40.0), ("gps", 120.0)])
        runs.append((core, snaps))
    (core_a, a), (core_b, b) = runs
    assert len(a) == len(b) > 1000
    for sa, sb in zip(a, b):
        assert sa.labels == sb.labels
        assert sa.diagnostics.get("frontend_switches") == sb.diagnostics.get("frontend_switches")
        for key, va in sa.values.items():
            vb = sb.values[key]
            assert va == vb or (va != va and vb != vb), (sa.time_s, key, va, vb)
    sel_a, sel_b = core_a.components[0].selector, core_b.components[0].selector
    assert sel_a.vote_count == sel_b.vote_count and sel_a.switch_count == sel_b.switch_count
    assert sel_a.switch_count > 2  # the loss switched providers: the vote had work to do


def _former_fpa_learn(self, phi_vec, alpha_meas, dt):
    """PitchFpaAoa._learn before front20 (generic sums over n), verbatim."""
    lam = math.exp(-dt / self.config.fpa_aoa_memory_s)
    P, th = self.P, self.theta
    n = self.n_params
    Pphi = [sum(P[i][j] * phi_vec[j] for j in range(n)) for i in range(n)]
    denom = self.R_ALPHA + sum(phi_vec[i] * Pphi[i] for i in range(n))
    K = [v / denom for v in Pphi]
    err = alpha_meas - sum(phi_vec[i] * th[i] for i in range(n))
    for i in range(n):
        th[i] += K[i] * err
    for i in range(n):
        for j in range(n):
            P[i][j] = (P[i][j] - K[i] * Pphi[j]) / lam
    a = min(1.0, dt / 10.0)
    self.resid_var += a * (err * err - self.resid_var)
    self.learn_time_s += dt


@pytest.mark.parametrize("offset", [True, False])
def test_fpa_aoa_learning_written_out_is_the_generic_sums(offset):
    from companion.estimators import EstimatorsConfig
    from companion.estimators.pitch_fpa_aoa import PitchFpaAoa

    cfg = EstimatorsConfig(fpa_aoa_offset=offset)
    a, b = PitchFpaAoa(cfg), PitchFpaAoa(cfg)
    rng = random.Random(9)
    for _ in range(2000):
        x = rng.uniform(0.0, 0.02)
        phi = [1.0, x] if offset else [x]
        alpha, dt = rng.gauss(0.05, 0.02), rng.uniform(0.0, 0.2)
        _former_fpa_learn(a, list(phi), alpha, dt)
        b._learn(list(phi), alpha, dt)
        assert (a.theta, a.P, a.resid_var, a.learn_time_s) == (b.theta, b.P, b.resid_var, b.learn_time_s)


class _FormerPair:
    """error_correlation._PairMoments.update before front20, verbatim."""

    def __init__(self):
        self.ij = self.ii = self.jj = 0.0
        self.w_ij = self.w_ii = self.w_jj = 0.0
        self.weight = 0.0
        self.last_t = None

    def update(self, t, e_i, e_j, s_i, s_j, memory_s):
        last = self.last_t
        if last is None:
            dt = 0.1
        else:
            dt = t - last
            if dt < 0.0:
                dt = 0.0
            elif dt > 1.0:
                dt = 1.0
        self.last_t = t
        if dt <= 0.0:
            return
        a = 1.0 - math.exp(-dt / memory_s)
        weight = self.weight
        if weight == 0.0:
            a = 1.0
        z_i, z_j = e_i / s_i, e_j / s_j
        self.ij += a * (z_i * z_j - self.ij)
        self.ii += a * (z_i * z_i - self.ii)
        self.jj += a * (z_j * z_j - self.jj)
        self.w_ij += a * (1.0 / (s_i * s_j) - self.w_ij)
        self.w_ii += a * (1.0 / (s_i * s_i) - self.w_ii)
        self.w_jj += a * (1.0 / (s_j * s_j) - self.w_jj)
        weight += dt
        self.weight = memory_s if memory_s < weight else weight


def test_correlation_learning_from_per_provider_products_is_the_pair_update():
    """``ErrorCorrelation.learn`` forming z, z², 1/σ² once per provider and one exp per
    interval = each pair updated from its two errors and σ (the former update)."""
    from companion.estimators.error_correlation import ErrorCorrelation
    from companion.physics import wrap_pi

    rng = random.Random(10)
    corr = ErrorCorrelation(20.0, 3.0)
    former = {}
    names = ("ekf", "a", "b", "c", "d")
    for i in range(1500):
        t = 0.1 * i + (rng.choice([0.0, 0.05, -0.2, 2.0]) if i % 50 == 7 else 0.0)
        ref = rng.gauss(0.0, 0.05)
        est = {n: Estimate(ref + rng.gauss(0.0, 0.03), rng.uniform(0.005, 0.05))
               for n in names if rng.random() < 0.85}
        if i % 97 == 11:
            est["a"] = Estimate(float("nan"), 0.01)  # left out, as before
        corr.learn(t, "roll", est, ref, True)
        errors = []
        for name in sorted(est):
            value, sigma = est[name]
            e = wrap_pi(value - ref)
            if sigma > 0.0 and math.isfinite(e) and math.isfinite(sigma):
                errors.append((name, e, sigma))
        for j, (a, ea, sa) in enumerate(errors):
            for b, eb, sb in errors[j + 1:]:
                former.setdefault(("roll", a, b), _FormerPair()).update(t, ea, eb, sa, sb, 20.0)
    assert set(corr.pairs) == set(former) and len(former) == 10
    fields = ("ij", "ii", "jj", "w_ij", "w_ii", "w_jj", "weight", "last_t")
    for key, pair in corr.pairs.items():
        assert [getattr(pair, f) for f in fields] == [getattr(former[key], f) for f in fields]


def test_a_malformed_compass_sample_in_a_batch_is_counted_once():
    """A field that cannot be levelled is counted as a bad sample (as on arrival), the
    good samples of its batch are still differentiated, the epochs go on."""
    from companion.samples import MagSample

    flight = kinematic_flight(circuit(), imu_rate_hz=25.0, seed=11)
    samples = [s for s in flight.samples if s.time_s < 30.0]
    bad_at = next(i for i, s in enumerate(samples) if isinstance(s, MagSample) and s.time_s > 20.0)
    good = samples[bad_at]
    samples.insert(bad_at, MagSample(good.time_s - 1e-4, good.log_time_s - 1e-4, ("x", 0.1, 0.2),
                                     source=good.source, instance=good.instance))
    core, snaps = run_pipeline(samples)
    frontend = core.components[0]
    assert frontend.bad_samples == 1
    assert snaps[-1].time_s > 29.0 and snaps[-1].values["roll_mag_heading_rate"] is not None


def _noisy_then_clean_compass(samples, seed, clean_from_s=15.0):
    """Compass 0 noisy all flight; compass 1, clean, joins at ``clean_from_s``: once
    calibrated its residual is far below compass 0's, so the frontend switches to it
    between epochs, with compass 0's samples still pending."""
    from dataclasses import replace

    from companion.samples import MagSample

    rng = random.Random(seed)
    out = []
    for s in samples:
        if isinstance(s, MagSample):
            out.append(replace(s, field_gauss=tuple(f + rng.gauss(0.0, 0.1)
                                                    for f in s.field_gauss)))
            if s.time_s >= clean_from_s:
                out.append(replace(s, instance=1))
            continue
        out.append(s)
    return out


def test_mag_batch_across_a_compass_switch(monkeypatch):
    """The flush before a compass switch (``_observe_mag``): the old compass's pending
    samples are levelled into the heading window before it is reset for the new one, so
    the batched outputs equal the per-sample ones across the switch. Without that flush
    the old compass's samples enter the new compass's window after the reset, and this
    test fails (checked by removing it)."""
    core_a, per_sample, core_b, batched = _both_paths(monkeypatch, 0.001, 3, _noisy_then_clean_compass)
    fa, fb = core_a.components[0].inputs, core_b.components[0].inputs
    assert fa._mag_key[1] == fb._mag_key[1] == 1  # the switch to compass 1 happened
    assert _assert_same_snapshots(per_sample, batched) > 100  # §2.5 read the heading rate
