"""The fusion horizon (``[ekf] att_fusion_horizon_s``, companion/ekf/fusion_horizon.py):
the attitude filter's clock runs H behind the newest IMU sample, so a GNSS fix up to H
late is fused in order — the same result as the in-order run, not an approximation.

Synthetic turns with exact truth (EKF alone), the course-bias configuration (crab
angle as a state, ψ aided by the GNSS gravity: ψ and the crab are told apart only in
turns, where the transported late fix of ``late.py`` left 0.14° of yaw).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_late_measurements import deliver_late

from companion.ekf import EkfConfig
from companion.ekf.fusion_horizon import ACCEL, GRAVITY, HorizonQueue
from companion.ekf.synthetic import angle_error, run_component
from companion.samples import GpsSample

COURSE_BIAS = dict(att_course_bias_state=True, att_gnss_gravity_aids_yaw=True,
                   att_gnss_gravity_yaw_consider_deg=2.5)


def _late_after(samples, t0, late_s):
    """The fixes from ``t0`` on delivered ``late_s`` after their time (the start, from
    the first fixes, as in order: a later first fix is another start, not a late fix)."""
    head = [s for s in samples if s.time_s < t0]
    return head + deliver_late([s for s in samples if s.time_s >= t0], GpsSample, late_s)


def _rms_deg(a, b):
    d = np.degrees(angle_error(a, b))
    return float(np.sqrt(np.nanmean(d ** 2)))


def test_queue_releases_by_time_then_kind_whatever_the_arrival_order():
    q = HorizonQueue()
    q.push(2.0, ACCEL, "a2")
    q.push(1.0, ACCEL, "a1")
    q.push(2.0, GRAVITY, "g2")  # arrived after the accel of its instant: fused before it
    q.push(3.0, GRAVITY, "g3")
    assert q.pop_due(0.5) == []
    assert q.pop_due(2.0) == [(ACCEL, "a1"), (GRAVITY, "g2"), (ACCEL, "a2")]
    assert len(q) == 1 and q.pop_due(10.0) == [(GRAVITY, "g3")] and len(q) == 0


@pytest.mark.parametrize("late_s", [0.07, 0.2])
def test_fix_within_the_horizon_is_fused_exactly_as_in_order(turning_flight, late_s):
    fl = turning_flight
    late = _late_after(fl.samples, 5.0, late_s)
    cfg = EkfConfig(**COURSE_BIAS, att_fusion_horizon_s=0.25)
    in_order, own = run_component(fl.samples, config=cfg), run_component(late, config=cfg)
    m = own.t > 5.0
    for axis in ("roll", "pitch", "yaw"):
        d = np.abs(angle_error(getattr(own, axis)[m], getattr(in_order, axis)[m]))
        assert np.nanmax(d) < 1e-9, (axis, float(np.nanmax(d)))
    counters = own.component.diagnostics()["counters"]
    assert counters["late_headings"] == 0 and counters["heading_updates"] > 200
    # without the horizon the same late fixes are transported (late.py): not exact
    plain = dataclasses.replace(cfg, att_fusion_horizon_s=0.0)
    transported = run_component(late, config=plain)
    assert transported.component.diagnostics()["counters"]["late_headings"] > 200
    assert _rms_deg(transported.yaw[m], run_component(fl.samples, config=plain).yaw[m]) > 0.05


def test_horizon_keeps_the_output_current(turning_flight):
    """The attitude is carried from the filter's clock to the newest IMU sample by the
    gyro (Fig. 8.1): against the truth the horizon costs nothing."""
    fl = turning_flight
    base = run_component(fl.samples, config=EkfConfig(**COURSE_BIAS))
    held = run_component(fl.samples, config=EkfConfig(**COURSE_BIAS, att_fusion_horizon_s=0.25))
    assert np.array_equal(base.t, held.t)
    m = base.t > 15.0
    for axis in ("roll", "pitch", "yaw"):
        truth = fl.truth_at(axis, base.t[m])
        assert _rms_deg(getattr(held, axis)[m], truth) <= _rms_deg(getattr(base, axis)[m], truth) + 0.03


@pytest.mark.parametrize("bad", [-0.01, 0.6, float("nan")])
def test_bad_horizon_is_refused(bad):
    with pytest.raises(ValueError, match="att_fusion_horizon_s"):
        EkfConfig(att_fusion_horizon_s=bad)
