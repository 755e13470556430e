"""The time base: order, duplicates, reordering, untimed messages, reboots, jumps."""

import math

from companion.samples import AirDataSample, GpsSample, ImuSample
from companion.timebase import TimeAligner, align

NAN = float("nan")


def imu(t, log_t, instance=0):
    return ImuSample(t, log_t, (0.0, 0.0, -9.8), (0.0, 0.0, 0.0), instance, "RAW_IMU")


def hud(log_t):
    return AirDataSample(NAN, log_t, ias_m_s=20.0, source="VFR_HUD")


def gps(t, log_t):
    return GpsSample(t, log_t, 3, source="GPS_RAW_INT")


def test_with_a_reorder_window_reordered_input_comes_out_in_time_order():
    samples = [imu(1.0, 101.0), imu(1.2, 101.2), imu(1.1, 101.25), imu(1.3, 101.3), imu(1.4, 101.4)]
    out = align(samples, reorder_window_s=0.2)
    assert [s.time_s for s in out] == [1.0, 1.1, 1.2, 1.3, 1.4]


def test_on_arrival_each_sample_leaves_at_once_and_a_late_stream_keeps_its_time():
    aligner = TimeAligner()  # reorder_window_s = 0: release on arrival
    out = []
    for s in [imu(1.00, 101.00), imu(1.02, 101.02), imu(1.04, 101.04)]:
        got = aligner.push(s)
        assert [x.time_s for x in got] == [s.time_s]  # nothing waits for another stream
        out += got
    late_fix = gps(0.97, 101.045)  # stamped 70 ms before the newest IMU sample
    assert [x.time_s for x in aligner.push(late_fix)] == [0.97]
    assert aligner.push(imu(1.06, 101.06))[0].time_s == 1.06
    assert aligner.flush() == [] and aligner.counters.get("late", 0) == 0


def test_on_arrival_a_sample_older_than_its_own_stream_is_dropped_and_counted():
    samples = [imu(1.0, 101.0), imu(1.2, 101.2), imu(1.1, 101.25), imu(1.3, 101.3)]
    aligner = TimeAligner()
    out = [x for s in samples for x in aligner.push(s)] + aligner.flush()
    assert [s.time_s for s in out] == [1.0, 1.2, 1.3]
    assert aligner.counters["late"] == 1


def test_duplicates_are_dropped_and_counted():
    aligner = TimeAligner()
    out = []
    for s in [imu(1.0, 101.0), imu(1.0, 101.01), imu(1.1, 101.1)]:
        out += aligner.push(s)
    out += aligner.flush()
    assert [s.time_s for s in out] == [1.0, 1.1]
    assert aligner.counters["duplicate"] == 1


def test_untimed_messages_get_autopilot_time_from_the_receive_clock():
    # autopilot clock = receive clock - 100 s
    samples = [imu(1.0, 101.0), imu(1.1, 101.1), hud(101.15), imu(1.2, 101.2)]
    out = align(samples, reorder_window_s=0.2)
    times = [s.time_s for s in out]
    assert times == sorted(times)
    hud_out = next(s for s in out if isinstance(s, AirDataSample))
    assert math.isclose(hud_out.time_s, 1.15, abs_tol=1e-9)
    # released on arrival: never ahead of the newest autopilot time received (a burst
    # of frames with one receive stamp would otherwise put it in the future)
    hud_out = next(s for s in align(samples) if isinstance(s, AirDataSample))
    assert math.isclose(hud_out.time_s, 1.1, abs_tol=1e-9)


def test_reboot_keeps_time_monotonic_and_is_counted():
    aligner = TimeAligner()
    samples = [imu(100.0 + 0.1 * i, 1000.0 + 0.1 * i) for i in range(10)]
    # autopilot reboots: its clock restarts at 0.5 s while the log clock runs on
    samples += [imu(0.5 + 0.1 * i, 1003.0 + 0.1 * i) for i in range(10)]
    out = []
    for s in samples:
        out += aligner.push(s)
    out += aligner.flush()
    times = [s.time_s for s in out]
    assert len(out) == 20
    assert all(b > a for a, b in zip(times, times[1:]))
    assert aligner.counters["autopilot_reboot"] == 1
    # spacing after the reboot is preserved
    assert math.isclose(times[11] - times[10], 0.1, abs_tol=1e-9)


def test_a_single_stray_timestamp_is_an_outlier_not_a_reboot():
    aligner = TimeAligner()
    samples = [imu(100.0 + 0.1 * i, 1000.0 + 0.1 * i) for i in range(5)]
    samples.append(imu(3.0, 1000.5))  # one corrupt time_boot
    samples += [imu(100.6 + 0.1 * i, 1000.6 + 0.1 * i) for i in range(5)]
    out = []
    for s in samples:
        out += aligner.push(s)
    out += aligner.flush()
    assert len(out) == 10
    assert aligner.counters["time_outlier"] == 1
    assert aligner.counters["autopilot_reboot"] == 0


def test_forward_time_jump_is_kept_as_a_gap_and_counted():
    aligner = TimeAligner()
    samples = [imu(10.0 + 0.1 * i, 50.0 + 0.1 * i) for i in range(5)]
    samples += [imu(500.0 + 0.1 * i, 50.5 + 0.1 * i) for i in range(5)]
    out = []
    for s in samples:
        out += aligner.push(s)
    out += aligner.flush()
    assert len(out) == 10 and out[5].time_s == 500.0
    assert aligner.counters["time_jump"] == 1


def test_garbage_receive_time_is_replaced_and_counted():
    aligner = TimeAligner()
    out = []
    for s in [imu(1.0, 101.0), imu(1.1, 8.1e12), imu(1.2, NAN), imu(1.3, 101.3)]:
        out += aligner.push(s)
    out += aligner.flush()
    assert len(out) == 4
    assert all(s.log_time_s < 200 for s in out)
    assert aligner.counters["bad_log_time"] == 2
