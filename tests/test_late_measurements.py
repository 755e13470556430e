"""Samples released on arrival (no global reorder wait, issue 15): a slow stream that
arrives after newer IMU samples is fused at its own time stamp, and the result equals
the in-order run within a bound.

* EKF level, synthetic turns with exact truth: every GPS fix 70 ms late.
* Whole core (every component), the real 10 Hz ArduPlane log: GPS fixes 70 ms late;
  then AHRS and air data late too (the estimators and health must not care).

The in-order run and the late run are the same samples, only in another order; the
late one also against the same late order fused as if each fix were valid when it
arrived (``[ekf] fuse_late_at_own_time = false``): the own-time path must be the
closer one.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from real_data import ALFA_TLOG, require

from companion.chain import SampleChain
from companion.config import load_config
from companion.ekf import EkfConfig
from companion.estimators.ahrs_provider import AhrsTracker
from companion.ekf.synthetic import angle_error, run_component
from companion.replay import open_input
from companion.samples import AirDataSample, AttitudeSample, GpsSample, ImuSample
from companion.timebase import TimeAligner

LATE_S = 0.07


def deliver_late(samples, kinds, late_s=LATE_S):
    """The same samples, those of ``kinds`` delivered after the primary-IMU samples up
    to their own time + ``late_s`` (with that IMU sample's receive time): what a link
    does to a slow stream that is ``late_s`` behind the IMU."""
    out, held = [], []
    for s in samples:
        if isinstance(s, kinds):
            held.append(s)
            continue
        out.append(s)
        if isinstance(s, ImuSample) and s.instance == samples_primary(samples):
            while held and s.time_s >= held[0].time_s + late_s - 1e-9:
                out.append(dataclasses.replace(held.pop(0), log_time_s=s.log_time_s))
    return out + held


def samples_primary(samples, _cache={}):
    key = id(samples)
    if key not in _cache:
        _cache[key] = next(s.instance for s in samples if isinstance(s, ImuSample))
    return _cache[key]


# -- EKF level ---------------------------------------------------------------------

def _rms_deg(a, b):
    d = np.degrees(angle_error(a, b))
    return float(np.sqrt(np.nanmean(d ** 2)))


#: the attitude model before issue 13's fourth pass (examples/ekf-course-as-heading.toml)
COURSE_AS_HEADING = dict(att_course_bias_state=False, att_gnss_gravity_aids_yaw=False,
                         gnss_nav_lag=False, att_gnss_gravity_yaw_consider_deg=5.0)


@pytest.mark.parametrize("model, yaw_bound, naive_share, truth_margin", [
    # six states, the course taken as the heading: the transported fix gives the
    # in-order result (measured 0.013° yaw, naive 0.895°)
    ("course_as_heading", 0.1, 0.2, 0.03),
    # the defaults, crab angle c as a state and ψ aided by the GNSS gravity: ψ and c are
    # told apart only in the turn, so *when* the fix's information arrives (70 ms later
    # than in order) moves ψ along that weak ψ − c direction — measured 0.158° (naive
    # 0.279°), against the truth in order 0.611°, late 0.662° (docs/ekf.md "A late fix
    # with ψ aided by the GNSS gravity"); with a fusion horizon the two are equal
    # (tests/test_ekf_fusion_horizon.py)
    ("defaults", 0.2, 0.65, 0.08),
])
def test_ekf_fuses_a_gps_fix_70ms_late_at_its_own_time(turning_flight, model, yaw_bound, naive_share,
                                                       truth_margin):
    fl = turning_flight
    keys = COURSE_AS_HEADING if model == "course_as_heading" else {}
    late = deliver_late(fl.samples, GpsSample)
    assert late != fl.samples and sorted(map(id, late)) != []
    in_order = run_component(fl.samples, config=EkfConfig(**keys))
    own = run_component(late, config=EkfConfig(**keys))
    naive = run_component(late, config=EkfConfig(fuse_late_at_own_time=False, **keys))
    assert np.array_equal(own.t, in_order.t)
    m = own.t > 15.0  # heading and position initialised
    counters = own.component.diagnostics()["counters"]
    assert counters["late_headings"] > 100 and counters["gnss_late"] > 100
    # heading: the fix moved to the filter's time with the gyro increment
    yaw_own, yaw_naive = _rms_deg(own.yaw[m], in_order.yaw[m]), _rms_deg(naive.yaw[m], in_order.yaw[m])
    assert yaw_own < yaw_bound and yaw_own < naive_share * yaw_naive, (yaw_own, yaw_naive)
    for axis in ("roll", "pitch"):
        assert _rms_deg(getattr(own, axis)[m], getattr(in_order, axis)[m]) < 0.3
    # position: the fix moved forward with its velocity (20 m/s × 70 ms = 1.4 m if not)
    dpos_own = np.sqrt(np.nanmean(np.sum((own.pos[m] - in_order.pos[m]) ** 2, axis=1)))
    dpos_naive = np.sqrt(np.nanmean(np.sum((naive.pos[m] - in_order.pos[m]) ** 2, axis=1)))
    assert dpos_own < 1.2 and dpos_own < 0.6 * dpos_naive, (dpos_own, dpos_naive)
    # and (nearly) as accurate against the truth as in order
    for axis in ("roll", "pitch", "yaw"):
        truth = fl.truth_at(axis, own.t[m])
        assert _rms_deg(getattr(own, axis)[m], truth) <= _rms_deg(getattr(in_order, axis)[m], truth) + truth_margin


# -- whole core, real log ----------------------------------------------------------

@pytest.fixture(scope="module")
def real_in_order():
    """The real 10 Hz log's samples in one global time order (what the time base gave
    with a reorder window), on the aligned clock."""
    source, batches, _ = open_input(require(ALFA_TLOG))
    aligner = TimeAligner(reorder_window_s=0.5)
    out = []
    try:
        for batch in batches:
            for s in batch:
                out.extend(aligner.push(s))
    finally:
        source.close()
    return tuple(out + aligner.flush())


def _replay(samples, **ekf):
    config = load_config()
    if ekf:
        config = dataclasses.replace(config, ekf=dataclasses.replace(config.ekf, **ekf))
    chain = SampleChain(config)
    snaps = [snap for s in samples for snap in chain.push(s)] + chain.flush()
    assert chain.core.errors == {}, chain.core.errors
    return chain, {round(s.time_s, 6): s for s in snaps}


def _diff_deg(a, b, name, settle_s=20.0):
    """RMS difference of channel ``name`` over the epochs both runs have, after the
    start-up (the EKF starts from the first GNSS fixes: a later fix, another start)."""
    common = sorted(set(a) & set(b))
    common = [t for t in common if t >= common[0] + settle_s]
    d = [math.degrees(angle_error(np.array(a[t].values[name]), np.array(b[t].values[name])))
         for t in common if a[t].values.get(name) is not None and b[t].values.get(name) is not None]
    assert len(d) > 0.8 * len(common), name
    return float(np.sqrt(np.mean(np.square(d))))


def test_whole_core_fuses_a_gps_fix_70ms_late_like_the_in_order_replay(real_in_order):
    samples = list(real_in_order)
    late = deliver_late(samples, GpsSample)
    chain_in, ref = _replay(samples)
    chain_late, own = _replay(late)
    _, naive = _replay(late, fuse_late_at_own_time=False)
    assert chain_late.aligner.counters.get("late", 0) == 0  # none lost: all released
    assert len(own) == len(ref) and set(own) == set(ref)  # the same IMU epochs
    ekf = next(c for c in chain_late.core.components if c.name == "ekf")
    assert ekf.counters["gnss_late"] > 300 and ekf.attitude.late_headings > 300
    # (measured: 0.24, 0.13, 0.13 deg; fused as if valid on arrival: 0.22, 0.38, 1.42;
    # course-bias defaults 0.20, 0.10, 0.16 deg, naive 0.21, 0.16, 1.20)
    for name, bound in (("ekf_roll", 0.35), ("ekf_pitch", 0.2), ("ekf_yaw", 0.2),
                        ("roll", 0.05), ("pitch", 0.05)):
        d_own = _diff_deg(own, ref, name)
        assert d_own < bound, (name, d_own)
    assert _diff_deg(own, ref, "ekf_yaw") < 0.2 * _diff_deg(naive, ref, "ekf_yaw")
    # pitch gains less since tilt13's yaw consider term keeps a yaw error out of the
    # tilt (measured after that merge: own 0.13 deg, naive 0.25 deg; 0.38 before it;
    # with the course-bias defaults of issue 13's fourth pass own 0.10, naive 0.16 deg:
    # both closer, the crab state takes up part of what naive fusion gets wrong)
    assert _diff_deg(own, ref, "ekf_pitch") < 0.7 * _diff_deg(naive, ref, "ekf_pitch")
    last = max(ref)
    assert {s: v.state for s, v in own[last].health.items()} == \
        {s: v.state for s, v in ref[last].health.items()}


def test_late_ahrs_and_air_data_do_not_break_estimators_or_health(real_in_order):
    """GPS, AHRS and air data all 70 ms behind the IMU (the real link: ATTITUDE and
    SCALED_PRESSURE ≤ 1 ms behind, GPS_RAW_INT ≤ 60 ms): no component error, the
    same health verdicts, the EKF as close as with only the GPS late."""
    samples = list(real_in_order)
    late = deliver_late(samples, (GpsSample, AttitudeSample, AirDataSample))
    assert sum(1 for a, b in zip(samples, late) if a is not b) > 1000
    _, ref = _replay(samples)
    chain, got = _replay(late)  # _replay asserts: no component error
    assert set(got) == set(ref) and chain.aligner.counters.get("late", 0) == 0
    states = lambda snaps: [tuple(sorted((k, v.state) for k, v in snaps[t].health.items()))
                            for t in sorted(snaps)]
    same = sum(a == b for a, b in zip(states(got), states(ref)))
    assert same > 0.99 * len(ref), same / len(ref)
    for name, bound in (("ekf_roll", 0.35), ("ekf_pitch", 0.2), ("ekf_yaw", 0.2)):
        assert _diff_deg(got, ref, name) < bound, name
    for t in got:
        assert all(v is None or math.isfinite(v) for v in got[t].values.values())
        assert got[t].labels.get("roll_source") in ("ahrs", "ekf", None)  # never an estimator


def test_ahrs_attitude_arriving_after_newer_gyro_samples_is_carried_through_them():
    """The frontend's AHRS provider: an attitude that arrives after gyro samples newer
    than it gives the attitude it would have given had it come first (in time order)."""
    gyro = [(10.0 + 0.1 * k, (0.3, -0.1 + 0.02 * k, 0.2)) for k in range(8)]
    att = (10.33, 0.2, 0.05, 1.0)
    in_order, late = AhrsTracker(), AhrsTracker()
    for t, w in gyro:
        if t > att[0] and in_order._base is None:
            in_order.on_attitude(*att)
        in_order.on_gyro(t, w)
    for t, w in gyro[:6]:  # the attitude arrives 0.2 s late: after the gyro at 10.5 s
        late.on_gyro(t, w)
    late.on_attitude(*att)
    for t, w in gyro[6:]:
        late.on_gyro(t, w)
    for now in (10.7, 10.75):
        a, b = in_order.current(now, True), late.current(now, True)
        assert max(abs(x - y) for x, y in zip(a, b)) < 1e-12
        assert abs(a[0] - att[1]) > 0.05  # propagated: not the sample's own attitude
