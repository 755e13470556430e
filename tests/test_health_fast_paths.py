"""Issue 15 (round 19): the health monitor's cheaper paths give the plain results bit
for bit, on the samples of the real 10 Hz log.

* ``trapezoid_means`` / ``numpy_sum`` (gps_pos~vel without numpy) equal
  ``np.trapezoid`` / ``np.sum``;
* ``slope_in_order`` on floats equals ``slope`` on numpy scalars (accel~gps);
* ``_window_mean3`` equals ``_mean3(window(...))`` (accel~gps's force mean);
* ``mag~ahrs_rotation``'s bisection over its AHRS rates gives the same verdicts as
  the linear scans it keeps for rates that went back in time;
* the state machine's fast path for a quiet OK sensor follows the same law (its
  equivalence with the general path: ``check_outputs_identical.py``).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from companion.health.buffers import SampleBuffers
from companion.health.checkbase import EpochInputs, slope, slope_in_order, window
from companion.health.checks_gps import _trapezoid, numpy_sum, trapezoid_means
from companion.health.checks_inertial import _mean3, _window_mean3
from companion.health.checks_mag import MagVsAhrsRotation
from companion.health.crosschecks import CrossCheckSpecs
from companion.health.state import Finding, SensorStateMachine
from companion.health_types import HealthState
from companion.replay import open_input
from companion.samples import AttitudeSample, GpsSample, ImuSample, MagSample
from tests.real_data import ALFA_TLOG, needs


def _real_samples():
    source, batches, _ = open_input(ALFA_TLOG)
    try:
        return [s for batch in batches for s in batch]
    finally:
        source.close()


def _bits(x) -> bytes:
    return np.float64(x).tobytes()


def test_numpy_sum_is_numpys_sum_bit_for_bit():
    rng = np.random.default_rng(5)
    for n in list(range(0, 129)) * 20:
        a = rng.normal(0.0, 1.0, n) * 10.0 ** rng.uniform(-6, 6, n)
        if rng.random() < 0.05:
            a = np.where(rng.random(n) < 0.5, -0.0, 0.0)  # signed zeros
        assert _bits(numpy_sum(a.tolist())) == _bits(a.sum())


@needs(ALFA_TLOG)
def test_gps_and_accel_windows_match_numpy_on_the_real_log():
    buf = SampleBuffers()
    windows = 0
    for s in _real_samples():
        if isinstance(s, ImuSample):
            buf.add_imu(s, None)
        if not isinstance(s, GpsSample) or buf.add_gps(s) is None:
            continue
        hist = buf.gps_hist
        win = [h for h in hist if hist[-1][0] - h[0] <= 2.0 and h[4] is not None]
        if len(win) < 4 or win[-1][0] - win[0][0] < 1.0:
            continue
        windows += 1
        span = win[-1][0] - win[0][0]
        t = np.array([h[0] for h in win])
        plain = (float(_trapezoid(np.array([h[4] for h in win]), t) / span),
                 float(_trapezoid(np.array([h[5] for h in win]), t) / span))
        assert [_bits(v) for v in trapezoid_means(win, span)] == [_bits(v) for v in plain]
        # accel~gps: the velocity slopes and the window mean of the specific force
        for k in (4, 5):
            y = [h[k] for h in win]
            assert _bits(slope_in_order(list(t.tolist()), y)) == _bits(slope(t, y))
        rows = window(buf.accel_hist, win[0][0], win[-1][0])
        mean, n = _window_mean3(buf.accel_hist, win[0][0], win[-1][0])
        assert n == len(rows)
        if rows:
            assert mean == _mean3(rows)
    assert windows > 500  # the real log's ~650 fixes almost all give a window


class _LinearMag(MagVsAhrsRotation):
    """The check with its rates searched linearly (its path after a time inversion)."""

    def _ordered(self) -> bool:
        return False


def _mag_run(check: MagVsAhrsRotation, events) -> list:
    out = []
    for kind, s in events:
        if kind == "mag":
            check.buf.add_mag(s, 0)
            continue
        epoch = EpochInputs(s, True, False, frozenset(), {}, {})
        st = check.evaluate(s.time_s, epoch)
        out.append((st.available, st.active, _bits(st.z or 0.0), _bits(st.residual or 0.0),
                    _bits(st.sigma or 0.0), st.detail))
    return out


@needs(ALFA_TLOG)
def test_mag_rotation_bisection_equals_the_linear_scans_on_the_real_log():
    events = []
    for s in _real_samples():
        if isinstance(s, MagSample) and s.instance == 0:
            events.append(("mag", s))
        elif isinstance(s, AttitudeSample) and s.source == "ATTITUDE":
            events.append(("ahrs", s))
    # one AHRS sample back in time mid-flight: the fast check falls back to the
    # scans while it is held, and bisects again once it has left the 50 rates
    i = next(k for k, (kind, _) in enumerate(events) if kind == "ahrs" and k > len(events) // 2)
    s = events[i][1]
    events.insert(i + 1, ("ahrs", AttitudeSample(s.time_s - 0.35, s.log_time_s, s.roll_rad,
                                                 s.pitch_rad, s.yaw_rad, s.rates_rad_s,
                                                 s.source)))
    spec = CrossCheckSpecs().mag_rotation
    fast = MagVsAhrsRotation(SampleBuffers(), spec)
    linear = _LinearMag(SampleBuffers(), spec)
    got, want = _mag_run(fast, events), _mag_run(linear, events)
    assert len(got) > 300 and sum(1 for g in got if g[0]) > 200
    assert got == want


def test_state_machine_quiet_ok_steps_follow_the_rise_law():
    """The fast path of a healthy sensor with nothing found: no transition, no
    flags, probability p += dt/(τ_rise + dt)·(1 − p) with dt clamped to [0, 1] s,
    clean time counted from the first clean epoch; a finding leaves it at once."""
    m = SensorStateMachine("gps")
    assert m.step(0.0, True, []) == (HealthState.OK, "data received and valid")
    m.probability = p = 0.25
    rise = m.timing.rise_tau_s
    now = 0.0
    for step in (0.1, 0.0, -0.05, 1.7, 0.25):
        now += step
        assert m.step(now, True, []) is None
        dt = min(max(step, 0.0), 1.0)
        p = p + (dt / (rise + dt)) * (1.0 - p) if dt else p
        assert _bits(m.probability) == _bits(p)
        assert m.flags == () and m.state is HealthState.OK and m._clean_since == 0.0
    change = m.step(now + 0.1, True, [Finding("timeout", True, "no gps data")])
    assert change is not None and change[0] is HealthState.FAILED and m._clean_since is None


def test_window_helpers_on_an_empty_or_partial_deque():
    hist = deque([(float(t) / 10, (t, -t, 2.0 * t)) for t in range(30)], maxlen=40)
    for t0, t1 in ((5.0, 9.0), (-1.0, 0.5), (0.95, 1.25), (1.0, 2.9)):
        rows = window(hist, t0, t1)
        mean, n = _window_mean3(hist, t0, t1)
        assert n == len(rows) and (mean is None) == (not rows)
        if rows:
            assert mean == _mean3(rows)


def test_instrument_vouch_decides_as_the_full_instrument():
    """The gyro scale check's vouching instrument (correlation test only) gives a fit
    exactly where the full instrumental-variable fit does."""
    from companion.health.checks_gyro_scale import _instrument, _instrument_is_strong

    rng = np.random.default_rng(4)
    outcomes = set()
    for k in range(3000):
        n = int(rng.integers(12, 100))
        x = rng.normal(0.0, 0.05, (n, 3))
        if k % 2:  # a correlated rate (the instrument is strong) half of the time
            x = np.cumsum(x, axis=0) * rng.uniform(0.01, 1.0)
        r = 0.3 * x + rng.normal(0.0, 0.01, (n, 3))
        w = 1.0 / (0.005 ** 2 + rng.normal(0.0, 0.01, (n, 3)) ** 2)
        use = rng.random(n - 2) < 0.85
        i, corr = k % 3, (0.0, 0.5, 0.7, 0.95)[k % 4]
        strong = _instrument(x[:, i], r[:, i], w[:, i], use, corr) is not None
        assert _instrument_is_strong(x[:, i], w[:, i], use, corr) is strong
        outcomes.add(strong)
    assert outcomes == {True, False}
