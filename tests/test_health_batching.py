"""Issue 15: the health monitor's cheaper paths give the verdicts of the plain ones.

* a validator processes its samples at the next check, in one loop: checked after
  every sample (per-sample processing) or only now and then (a batch per epoch),
  it must judge alike, on streams with every kind of bad input;
* the running median of the noise statistic kept on a sorted window equals the
  median of the window;
* the attitude vote creates a pair's per-axis residual at its first value: a
  residual only ever fed ``None`` is indistinguishable from a new one, and the
  vote's residual equals a plain LearnedResidual fed the same differences;
* a sample type the monitor has not seen (a subclass) is still judged.
"""

from __future__ import annotations

import math
import random
import statistics

import pytest

from companion.core import SensorCache
from companion.health.attitude_vote import AttitudeVote
from companion.health.checkbase import EpochInputs
from companion.health.component import HealthMonitor
from companion.health.crosschecks import CrossCheckSpecs
from companion.health.residuals import LearnedResidual
from companion.health.validators import SignalValidator, ValidatorSpec
from companion.physics import wrap_pi
from companion.samples import AttitudeSample, ImuSample

SPECS = {
    "accel": (ValidatorSpec(low=-160.0, high=160.0, noise_floor=0.3), 3),
    "mag": (ValidatorSpec(low=-4.0, high=4.0, norm_low=0.05, norm_high=2.0, noise_floor=0.005), 3),
    "airspeed": (ValidatorSpec(low=-1.0, high=120.0, stuck_min_abs=3.0, noise_floor=0.5), 1),
    "ahrs": (ValidatorSpec(low=(-3.2, -1.6, -6.3), high=(3.2, 1.6, 6.3), noise_floor=0.01), 3),
    "imu": (ValidatorSpec(noise_ratio=math.inf), 0),
    "eps": (ValidatorSpec(stuck_eps=1e-3, noise_warmup_s=2.0), 2),
}


def _stream(seed: int, n_values: int, n: int = 3000):
    """(t, values, gate, range_values) with NaN/None, out-of-range, repeats, stuck
    runs, duplicate and late stamps, 10 s gaps and noise bursts."""
    rng = random.Random(seed)
    t, out, held = 100.0, [], None
    for k in range(n):
        r = rng.random()
        if r < 0.01:
            t += 10.5  # a long gap: the statistics restart
        elif r < 0.02:
            t -= 0.05  # late / out of order
        elif r > 0.03:
            t += rng.choice((0.02, 0.02, 0.02, 0.1, 0.0))
        vals = [5.0 + (4.0 if 1000 < k < 1100 else 0.05) * rng.gauss(0, 1)
                for _ in range(n_values)]
        r = rng.random()
        if r < 0.02 and vals:
            vals[rng.randrange(len(vals))] = None if rng.random() < 0.5 else math.nan
        elif r < 0.04 and vals:
            vals[0] = 500.0
        if 400 < k < 460 or 2000 < k < 2010:
            held = held or tuple(vals)
            vals = list(held)  # stuck
        else:
            held = None
        rv = None
        if n_values == 3 and rng.random() < 0.3:
            rv = (vals[0], vals[1], 10.0 if rng.random() < 0.05 else 0.5)
        out.append((t, tuple(vals), rng.random() < 0.8, rv))
    return out


def _state(v: SignalValidator, now: float):
    r = v.check(now)
    return (r.flags, r.confidence, r.noise_rms, r.noise_baseline, v.samples, v.errors, v.late,
            v.repeats, v.timeout_s(), v.median_interval_s(), v.stuck_hold_s(), v.last_time_s,
            v.flags_at(now))


@pytest.mark.parametrize("kind", sorted(SPECS))
@pytest.mark.parametrize("seed", [1, 2])
def test_batched_validator_judges_like_per_sample(kind, seed):
    spec, n_values = SPECS[kind]
    per_sample, batched = SignalValidator(kind, spec), SignalValidator(kind, spec)
    rng = random.Random(seed + 100)
    due = rng.randint(1, 25)
    checked = flagged = 0
    for t, vals, gate, rv in _stream(seed, n_values):
        per_sample.put(t, vals, gate, rv)
        per_sample.check(t)  # processed at once, as before
        batched.put(t, vals, gate, rv)
        due -= 1
        if due == 0:  # an epoch: the batch is processed now
            due = rng.randint(1, 25)
            now = t + rng.choice((0.0, 0.05, 3.0))
            a, b = _state(per_sample, now), _state(batched, now)
            assert repr(a) == repr(b)  # repr: a NaN baseline equals itself
            checked += 1
            flagged += bool(a[0])
    assert checked > 100 and flagged > 5  # the streams did exercise the flags


def test_kept_sorted_noise_window_is_the_median_of_the_window():
    spec = ValidatorSpec(noise_window=25, noise_ratio=4.0)
    v = SignalValidator("x", spec)
    rng = random.Random(7)
    xs = [(rng.gauss(0, 1), rng.gauss(0, 1), rng.gauss(0, 1)) for _ in range(400)]
    for k, x in enumerate(xs):
        v.put(k * 0.02, x)
        if k % 7 == 0 and k >= 40:
            d2 = [sum(abs(a - 2.0 * b + c) for a, b, c in zip(*xs[j - 2:j + 1])) / math.sqrt(6.0)
                  for j in range(k - 24, k + 1)]
            assert v.check(k * 0.02).noise_rms == statistics.median(d2)


def test_a_residual_fed_only_none_is_a_new_one():
    spec = CrossCheckSpecs().attitude
    idle, fresh = LearnedResidual("a", spec), LearnedResidual("a", spec)
    for k in range(30):
        assert idle.update(k * 0.1, None).residual is None
    rng = random.Random(3)
    for k in range(30, 400):
        r = 0.02 * rng.gauss(0, 1) + (0.5 if k > 300 else 0.0)
        assert idle.update(k * 0.1, r, 0.01) == fresh.update(k * 0.1, r, 0.01)


def test_vote_residual_equals_a_plain_residual_of_the_pair():
    spec = CrossCheckSpecs().attitude
    vote = AttitudeVote(spec, {"roll_gravity": ("accel",)})
    plain = LearnedResidual("ahrs~roll_gravity.roll", spec)
    rng = random.Random(5)
    active = 0
    for k in range(600):
        now = 10.0 + 0.1 * k
        roll = 0.3 * math.sin(0.05 * k)
        est = roll + 0.01 * rng.gauss(0, 1) + (0.4 if k > 450 else 0.0)
        ahrs = AttitudeSample(now, now, roll, 0.02, 3.1, None, "ATTITUDE")
        values = {"roll_gravity": None if 200 < k < 220 else est}
        diag = {"estimators": {"roll_gravity": {"sigma_rad": 0.02}}}
        out = vote.evaluate(now, EpochInputs(ahrs, True, True, frozenset(), values, diag))
        st = out["ahrs~roll_gravity"]
        ref = plain.update(now, None if values["roll_gravity"] is None else wrap_pi(roll - est),
                           math.hypot(0.0, 0.02))
        assert (st.z, st.residual, st.sigma, st.active, st.hard) == \
            (ref.z, ref.residual, ref.sigma, ref.active, ref.hard)
        assert st.detail == ("ahrs~roll_gravity.roll" if ref.residual is not None or ref.active
                             else "")
        active += st.active
    assert active > 0  # the 0.4 rad step was seen
    # pitch and yaw of that pair never had a value: no residual was made for them
    assert vote.residuals["ahrs~roll_gravity"][1:] == [None, None]


def test_a_sample_subclass_is_judged_like_its_base():
    class TaggedImu(ImuSample):
        __slots__ = ()

    monitor = HealthMonitor()
    cache = SensorCache()
    for k in range(20):
        s = TaggedImu(k * 0.02, k * 0.02, (0.1 * k, 0.0, -9.8), (0.01, 0.0, 0.0), 0, "RAW_IMU")
        monitor.observe(s, cache)
    assert monitor.validators["accel"]["RAW_IMU"].samples == 20
    assert len(monitor.checks.buffers.accel_hist) == 20


def test_timeout_follows_the_last_41_intervals():
    spec = ValidatorSpec()
    v = SignalValidator("x", spec)
    rng = random.Random(11)
    times = [0.0]
    for k in range(300):
        times.append(times[-1] + (rng.choice((0.1, 0.1, 0.1, 0.4, 1.3)) if k < 200 else 0.1))
        v.put(times[-1], (rng.gauss(0, 1),))
        if k % 13 == 0 and k > 5:
            dts = [b - a for a, b in zip(times[1:], times[2:])]  # the first put has none
            recent = sorted(dts[-41:])
            med = statistics.median(recent)
            p90 = recent[min(len(recent) - 1, int(0.9 * len(recent)))]
            base = min(max(spec.timeout_factor * med, spec.min_timeout_s), spec.max_timeout_s)
            expected = min(max(base, spec.interval_factor * med, spec.quantile_factor * p90),
                           spec.cap_timeout_s)
            assert v.timeout_s() == expected
    assert v.timeout_s() == pytest.approx(0.4)  # 41 intervals of 0.1 s: 4 x median


def test_a_malformed_value_is_a_bad_sample_not_a_lost_batch():
    v = SignalValidator("x", ValidatorSpec(low=-10.0, high=10.0))
    for k in range(10):
        v.put(k * 0.1, (1.0 + 0.01 * k, 2.0, 3.0))
    v.put(1.0, ("not a number", 2.0, 3.0))
    v.put(1.1, None)
    assert "non_finite" in v.check(1.1).flags  # two bad samples in a row: a hard finding
    for k in range(12, 20):
        v.put(k * 0.1, (1.0 + 0.01 * k, 2.0, 3.0))
    assert v.check(1.9).flags == ()  # good again, nothing of the batch lost
    assert v.samples == 20 and v.errors == 2 and v.last_time_s == pytest.approx(1.9)
