"""The hot-path refactors of issue 15 give the very numbers of the code they replaced.

* the AHRS tracker applies its gyro steps when the attitude is read, not per sample:
  reading after every sample (the old eager order) and reading only now and then give
  bit-identical attitudes, late attitudes, gaps and the pending-step bound included;
* eq. (1) written out in ``_propagate`` = the sub-steps through ``euler_rates``;
* the time base's running offset maximum = ``max`` of its window, reboots included;
* the compass calibration's ``wants`` = "``update`` would take this sample";
* the tlog reader without pymavlink's link state yields the same messages and receive
  times as pymavlink's own reader, on a clean and on a corrupted log;
* the dispatch tables still serve a subclass of a sample type.
"""

import math
import random

import pytest
from pymavlink import mavutil

from companion.core import SensorCache
from companion.estimators import ahrs_provider
from companion.estimators.ahrs_provider import MAX_PENDING, AhrsTracker, _propagate
from companion.estimators.config import EstimatorsConfig
from companion.estimators.inputs import InputBuilder
from companion.estimators.mag_calibration import MagCalibrator
from companion.estimators.signals import euler_rates
from companion.physics import wrap_2pi, wrap_pi
from companion.samples import ImuSample
from companion.timebase import TimeAligner
from mavlink_bridge.logs import open_log

from tests.tlog import level_flight


def _propagate_through_euler_rates(att, w0, w1, dt, substep_s):
    """The former ``_propagate``, verbatim: the reference."""
    roll, pitch, yaw = att
    n = max(1, int(math.ceil(dt / substep_s)))
    h = dt / n
    for k in range(n):
        a = (k + 0.5) / n
        p, q, r = (u + a * (v - u) for u, v in zip(w0, w1))
        droll, dpitch, dyaw = euler_rates(roll, pitch, p, q, r)
        roll += droll * h
        pitch = max(-math.pi / 2, min(math.pi / 2, pitch + dpitch * h))
        yaw += dyaw * h
    return wrap_pi(roll), pitch, wrap_2pi(yaw)


def test_written_out_euler_kinematics_give_the_same_numbers():
    rng = random.Random(3)
    for _ in range(3000):
        att = (rng.uniform(-3.2, 3.2), rng.choice([rng.uniform(-1.6, 1.6), 1.5705, -1.5707963]),
               rng.uniform(-7.0, 7.0))
        w0 = tuple(rng.gauss(0.0, 1.5) for _ in range(3))
        w1 = tuple(rng.gauss(0.0, 1.5) for _ in range(3))
        dt = rng.choice([0.02, 0.0201, 0.1, 0.4, rng.uniform(0.0, 0.6)])
        assert _propagate(att, w0, w1, dt, 0.02) == _propagate_through_euler_rates(att, w0, w1, dt, 0.02)


def _gyro_stream(seed, n=900):
    """Jittered 50 Hz gyro with gaps, a reordered sample and AHRS samples, some late."""
    rng = random.Random(seed)
    events, t = [], 10.0
    for k in range(n):
        t += rng.choice([0.02, 0.02, 0.019, 0.023, 0.02]) + (0.8 if k == 300 else 0.0)
        w = (0.3 * math.sin(0.05 * k), rng.gauss(0.0, 0.2), 0.1 + rng.gauss(0.0, 0.1))
        events.append(("gyro", t, w))
        if k == 500:
            events.append(("gyro", t - 0.01, w))  # older than the last: not the newest
        if k % 7 == 3:
            lag = 0.05 if k % 3 else 0.0  # some attitudes arrive after newer gyro samples
            events.append(("att", t - lag, (rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3),
                                            rng.uniform(0.0, 6.2))))
    return events


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_lazy_ahrs_propagation_equals_propagating_every_sample(seed):
    eager, lazy = AhrsTracker(), AhrsTracker()
    reads = 0
    for i, (kind, t, v) in enumerate(_gyro_stream(seed)):
        for tracker in (eager, lazy):
            if kind == "gyro":
                tracker.on_gyro(t, v)
            else:
                tracker.on_attitude(t, *v)
        eager.current(t, use_gyro=True)  # forces every step at once: the old order
        if i % 11 == 0:  # the lazy one is read now and then, at and after the sample
            for now in (t, t + 0.013):
                assert lazy.current(now, True) == eager.current(now, True)
                assert lazy.sigma(now, 0.02, True) == eager.sigma(now, 0.02, True)
                reads += 1
    assert reads > 100


def test_lazy_ahrs_steps_beyond_the_pending_bound_are_applied_in_order():
    eager, lazy = AhrsTracker(max_age_s=10.0), AhrsTracker(max_age_s=10.0)
    for tracker in (eager, lazy):
        tracker.on_attitude(0.0, 0.1, 0.05, 1.0)
    for k in range(1, 3 * MAX_PENDING + 5):
        t, w = 0.02 * k, (0.2, -0.1 + 0.001 * k, 0.15)
        eager.on_gyro(t, w)
        eager.current(t, True)
        lazy.on_gyro(t, w)
        assert len(lazy._pending) < MAX_PENDING  # memory stays bounded
    assert lazy.current(t, True) == eager.current(t, True)
    assert abs(lazy.current(t, True)[0] - 0.1) > 0.1  # it did propagate


def test_time_base_running_offset_maximum_is_the_window_maximum():
    rng = random.Random(5)
    aligner = TimeAligner()
    raw, log = 100.0, 1_700_000_000.0
    checked = 0
    for k in range(3000):
        raw += 0.02
        log += 0.02 + rng.choice([0.0, 0.0, 0.004, 0.03, -0.01])  # link delay jitter
        if k == 1500:
            raw = 5.0  # an autopilot reboot: the clock restarts
        if k == 2200:
            log += 7200.0  # the receive clock steps (two sessions)
        aligner.push(ImuSample(raw, log, (0.0, 0.0, -9.8), (0.0, 0.0, 0.0)))
        if aligner._recent_offsets:
            assert aligner._offset == max(aligner._recent_offsets)
            checked += 1
    assert checked > 2900
    assert aligner.counters["autopilot_reboot"] == 1


def test_compass_calibration_wants_exactly_the_samples_it_takes():
    rng = random.Random(7)
    cal, t = MagCalibrator(), 0.0
    for _ in range(2000):
        t += rng.choice([0.005, 0.02, 0.05, 0.1, 0.3])
        wanted, before = cal.wants(t), cal._last_t
        cal.update(t, (0.2, 0.01, 0.4), 0.1, 0.02, 1.0)
        assert wanted == (cal._last_t != before or before is None)


def _reference_reader(path):
    mavutil.set_dialect("ardupilotmega")
    conn = mavutil.mavlogfile(str(path), robust_parsing=True)
    out = []
    while True:
        msg = conn.recv_msg()
        if msg is None:
            return out
        out.append((msg.get_type(), msg._timestamp, bytes(msg.get_msgbuf())))


def test_tlog_reader_yields_what_pymavlink_reads(tmp_path):
    clean = level_flight(tmp_path / "clean.tlog", seconds=8.0)
    data = bytearray(clean.read_bytes())
    rng = random.Random(11)
    for _ in range(40):  # flipped bytes: bad CRCs, bad prefixes, garbage stamps
        data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
    del data[len(data) // 2: len(data) // 2 + 17]  # a cut frame
    corrupt = tmp_path / "corrupt.tlog"
    corrupt.write_bytes(bytes(data))
    for path in (clean, corrupt):
        ours = [(m.get_type(), t, bytes(m.get_msgbuf())) for m, t in open_log(path)]
        ref = _reference_reader(path)
        assert ours == ref
        assert len(ours) > 100
    assert any(kind == "BAD_DATA" for kind, _, _ in _reference_reader(corrupt))


class _TaggedImu(ImuSample):
    """A subclass of a sample type (as a caller might make): served like its base."""

    __slots__ = ()


def test_dispatch_tables_serve_a_subclass_of_a_sample_type():
    sample = _TaggedImu(1.0, 1.0, (0.0, 0.0, -9.8), (0.01, 0.02, 0.03))
    cache = SensorCache()
    cache.store(sample)
    assert cache.imu is sample and cache.primary_imu_instance == 0
    builder = InputBuilder(EstimatorsConfig())
    builder.observe(sample, cache)
    assert builder._imu_lp is not None and builder.ahrs._gyro == (1.0, (0.01, 0.02, 0.03))
    assert builder.bad_samples == 0
    assert ahrs_provider.AHRS_SOURCES  # (module imported as the tracker uses it)
