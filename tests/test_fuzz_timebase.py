"""Property tests of the time base: random multi-stream input with jitter, gaps,
reboots, clock jumps, duplicates, NaN and garbage stamps. The output is strictly
ordered per stream, never goes back overall with a reorder window, has finite times, and every input
sample is either released or counted as dropped."""

from __future__ import annotations

import math

from hypothesis import given, settings, strategies as st

from companion.samples import AirDataSample, GpsSample, ImuSample, stream_key
from companion.timebase import TimeAligner

MANY = settings(max_examples=200, deadline=None)
DROPS = ("late", "duplicate", "time_outlier", "untimed_before_clock")


def make(kind: str, t: float, log_t: float):
    if kind == "imu0":
        return ImuSample(t, log_t, (0.0, 0.0, -9.8), (0.0, 0.0, 0.0), 0, "RAW_IMU")
    if kind == "imu1":
        return ImuSample(t, log_t, (0.0, 0.0, -9.8), (0.0, 0.0, 0.0), 1, "SCALED_IMU2")
    if kind == "gps":
        return GpsSample(t, log_t, 3, source="GPS_RAW_INT")
    return AirDataSample(math.nan, log_t, ias_m_s=20.0, source="VFR_HUD")  # untimed


events = st.lists(st.tuples(
    st.sampled_from(["imu0", "imu0", "imu1", "gps", "hud"]),
    st.one_of(st.just(0.02), st.floats(0.0, 0.3), st.sampled_from([0.0, 2.0, 7.0, 100.0])),  # dt
    st.sampled_from(["ok"] * 12 + ["reboot", "jump_back", "nan_time", "nan_log", "garbage_log",
                                   "dup", "late", "huge_time", "log_step"]),
), min_size=1, max_size=120)


def stream_of(events_list):
    """Turn generated events into samples: one autopilot clock, one receive clock."""
    boot, log_t, out = 5.0, 1.7e9, []
    for kind, dt, fault in events_list:
        boot += dt
        log_t += dt
        t, lt = boot, log_t + 0.01
        if fault == "reboot":
            boot = t = 0.3
        elif fault == "jump_back":
            t = boot - 3.0
        elif fault == "nan_time" and kind != "hud":
            t = math.nan
        elif fault == "nan_log":
            lt = math.nan
        elif fault == "garbage_log":
            lt = log_t + 1e4
        elif fault == "huge_time":
            t = 1.8e13  # uint64 µs at its top
        elif fault == "log_step":
            log_t += 7200.0
            lt = log_t
        sample = make(kind, t, lt)
        out.append(sample)
        if fault == "dup":
            out.append(sample)
        elif fault == "late" and len(out) > 3:
            out.insert(len(out) - 3, out.pop())  # delivered three places early
    return out


def check(samples, aligner_kwargs=None):
    aligner = TimeAligner(**(aligner_kwargs or {}))
    released = []
    for s in samples:
        released.extend(aligner.push(s))
    released.extend(aligner.flush())
    dropped = sum(aligner.counters.get(k, 0) for k in DROPS)
    assert len(released) + dropped == len(samples), aligner.to_dict()
    assert aligner._heap == [] and aligner._candidate is None
    last_by_stream, last = {}, -math.inf
    ordered = aligner.reorder_window_s > 0.0  # on arrival only each stream is ordered
    for s in released:
        assert math.isfinite(s.time_s) and math.isfinite(s.log_time_s), s
        assert s.time_s >= last or not ordered, "overall order"
        key = stream_key(s)
        assert s.time_s > last_by_stream.get(key, -math.inf), "per-stream strict order"
        last_by_stream[key] = s.time_s
        last = max(last, s.time_s)
    return aligner, released


@MANY
@given(events)
def test_random_streams_come_out_ordered_finite_and_accounted(ev):
    check(stream_of(ev))
    check(stream_of(ev), dict(reorder_window_s=0.2))  # the global order, as before


@settings(max_examples=60, deadline=None)
@given(events, st.floats(0.0, 2.0), st.floats(0.01, 100.0), st.floats(0.01, 100.0))
def test_any_valid_time_base_setting_keeps_the_properties(ev, window, forward, backstep):
    check(stream_of(ev), dict(reorder_window_s=window, max_forward_jump_s=forward,
                              reboot_backstep_s=backstep))


@MANY
@given(st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True),
                          st.floats(allow_nan=True, allow_infinity=True)), max_size=60))
def test_arbitrary_float_times_never_raise(pairs):
    # Not only the realistic range: any float pair, NaN and ±inf included.
    aligner = TimeAligner()
    n = 0
    for t, lt in pairs:
        n += len(aligner.push(ImuSample(t, lt, (0.0, 0.0, -9.8), (0.0, 0.0, 0.0), 0, "RAW_IMU")))
    n += len(aligner.flush())
    assert n + sum(aligner.counters.get(k, 0) for k in DROPS) == len(pairs)


def test_reboot_after_a_buffered_flush_is_still_a_reboot():
    # delayed_delivery must not swallow a real reboot: after a reboot a stream's time
    # goes back below its own last sample.
    samples = [make("imu0", 10.0 + 0.02 * i, 100.0 + 0.02 * i) for i in range(100)]
    samples += [make("imu0", 0.3 + 0.02 * i, 104.0 + 0.02 * i) for i in range(50)]
    aligner, out = check(samples)
    assert aligner.counters["autopilot_reboot"] == 1 and len(out) == 150
