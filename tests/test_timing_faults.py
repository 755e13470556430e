"""Timing faults through the real sample chain (time base → injector → core with
every component): irregular rates, bursts, a stream stalling then flooding,
autopilot reboots, receive-clock jumps in a tlog, duplicated and reordered
messages. Outputs stay finite and ordered, and health says a stalled stream is
timed out (and the frontend stops using it) while it is gone.

The flight is tests/tlog.py's level flight (10° roll, heading 90°, 20 m/s), decoded
once; each test rewrites the sample stream the way a bad link would.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import random
from functools import lru_cache
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

from companion.health_types import HealthState
from companion.replay import replay_log
from companion.chain import SampleChain
from companion.samples import AttitudeSample, GpsSample, ImuSample, MagSample
from companion.timebase import TimeAligner
from mavlink_bridge.decode import Decoder
from mavlink_bridge.logs import open_log
from tlog import level_flight

ROLL_DEG = 0.0  # straight and level: every roll estimator agrees (tlog.py has no turn rate)
T0 = 10.0  # first autopilot time of the flight (tlog.level_flight t0_boot)


@lru_cache(maxsize=None)
def _flight(seconds: float, folder: str):
    path = level_flight(Path(folder) / f"flight_{seconds}.tlog", seconds=seconds, roll_deg=ROLL_DEG)
    decoder = Decoder()
    return tuple(s for msg, t in open_log(path) for s in decoder.decode(msg, t))


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    folder = str(tmp_path_factory.mktemp("flights"))
    return lambda seconds=14.0: list(_flight(seconds, folder))


def run(samples):
    chain = SampleChain()
    snaps = []
    for sample in samples:
        snaps.extend(chain.push(sample))
    snaps.extend(chain.flush())
    return chain, snaps


def check_outputs(chain, snaps, n_in):
    assert chain.samples_in == n_in
    times = [s.time_s for s in snaps]
    assert all(math.isfinite(t) for t in times)
    assert all(b > a for a, b in zip(times, times[1:])), "epochs must strictly advance"
    for snap in snaps:
        for name, value in snap.values.items():
            assert value is None or math.isfinite(value), (name, value)
    assert chain.core.errors == {}, chain.core.errors


def roll_ok_fraction(snaps, tol_deg=3.0, settle_s=1.0):
    """Share of epochs (after the first ``settle_s``) with a roll output near the truth."""
    rolls = [s.values.get("roll") for s in snaps if s.time_s >= snaps[0].time_s + settle_s]
    good = [r for r in rolls if r is not None and abs(math.degrees(r) - ROLL_DEG) < tol_deg]
    return len(good) / max(len(rolls), 1)


def is_(kind, source=None):
    return lambda s: isinstance(s, kind) and (source is None or s.source == source)


def shift(sample, dt=0.0, dlog=0.0):
    return dataclasses.replace(sample, time_s=sample.time_s + dt, log_time_s=sample.log_time_s + dlog)


def at(snaps, t_rel):
    """The snapshot nearest to T0 + t_rel."""
    return min(snaps, key=lambda s: abs(s.time_s - (T0 + t_rel)))


# -- rates, bursts -----------------------------------------------------------------

def test_clean_flight_is_the_baseline(flight):
    samples = flight()
    chain, snaps = run(samples)
    check_outputs(chain, snaps, len(samples))
    assert roll_ok_fraction(snaps) > 0.95
    assert all(v.state is HealthState.OK for v in snaps[-1].health.values())


def test_irregular_rates_and_jitter_keep_outputs_finite_and_close(flight):
    rng = random.Random(3)
    samples = [shift(s, dt=rng.uniform(-0.004, 0.004) if math.isfinite(s.time_s) else 0.0,
                     dlog=rng.uniform(0.0, 0.05))
               for s in flight() if rng.random() > 0.3]  # 30 % lost at random, jittered
    chain, snaps = run(samples)
    check_outputs(chain, snaps, len(samples))
    assert roll_ok_fraction(snaps) > 0.9


def test_bursts_of_frames_received_together(flight):
    # The link delivers everything of each half second at once (one receive time).
    samples = [dataclasses.replace(s, log_time_s=math.ceil(s.log_time_s * 2) / 2) for s in flight()]
    chain, snaps = run(samples)
    check_outputs(chain, snaps, len(samples))
    assert roll_ok_fraction(snaps) > 0.9
    # no epoch lost to the bursts: every IMU sample is one (fast or slow; a snapshot
    # only at the slow ones since the core's two rates, [core] slow_rate_hz)
    epochs = chain.core.epochs + chain.core.fast_epochs
    assert epochs > 0.9 * sum(1 for s in samples if isinstance(s, ImuSample) and s.instance == 0)
    assert len(snaps) == chain.core.epochs


# -- a stream stalls, then floods ----------------------------------------------------

def stall_then_flood(samples, match, start, end):
    """Samples of ``match`` between T0+start and T0+end are held back and then all
    arrive at once (receive time of the stall's end), as a buffering radio does."""
    held, out = [], []
    flood_log = None
    for s in samples:
        t = s.time_s if math.isfinite(s.time_s) else s.log_time_s - samples[0].log_time_s + T0
        if match(s) and T0 + start <= t < T0 + end:
            held.append(s)
            continue
        if held and t >= T0 + end and flood_log is None:
            flood_log = s.log_time_s
            out.extend(dataclasses.replace(h, log_time_s=flood_log) for h in held)
        out.append(s)
    return out, len(held)


def test_gps_stall_is_timed_out_by_health_then_recovers(flight):
    samples, n_held = stall_then_flood(flight(16.0), is_(GpsSample), 4.0, 10.0)
    assert n_held > 20
    chain, snaps = run(samples)
    check_outputs(chain, snaps, len(samples))
    during = at(snaps, 8.0)
    gps = during.health["gps"]
    assert gps.state in (HealthState.SUSPECT, HealthState.FAILED) and "timeout" in gps.flags
    assert during.labels.get("track_source") != "gps"
    # the flood is older than what already left the time base: dropped and counted
    assert chain.aligner.counters["late"] >= n_held - 2
    end = snaps[-1].health["gps"]
    assert "timeout" not in end.flags and end.state is not HealthState.FAILED
    assert roll_ok_fraction(snaps) > 0.9


def test_ahrs_stall_fails_over_to_the_estimators(flight):
    samples, n_held = stall_then_flood(flight(16.0), is_(AttitudeSample), 4.0, 10.0)
    chain, snaps = run(samples)
    check_outputs(chain, snaps, len(samples))
    during = [s for s in snaps if T0 + 6.0 <= s.time_s <= T0 + 9.5]
    assert during and all(s.labels.get("roll_source") != "ahrs" for s in during)
    assert during[-1].health["ahrs"].state in (HealthState.SUSPECT, HealthState.FAILED)
    assert "timeout" in during[-1].health["ahrs"].flags
    assert sum(s.values.get("roll") is not None for s in during) > 0.9 * len(during)


def test_imu_stall_keeps_epochs_at_the_minimum_rate_and_is_flagged(flight):
    is_imu = lambda s: isinstance(s, (ImuSample, MagSample))  # noqa: E731 - RAW_IMU carries both
    samples, n_held = stall_then_flood(flight(14.0), is_imu, 4.0, 9.0)
    chain, snaps = run(samples)
    check_outputs(chain, snaps, len(samples))
    during = [s for s in snaps if T0 + 5.0 <= s.time_s <= T0 + 8.5]
    assert 10 <= len(during) <= 60  # ~10 Hz from the other streams, not 20 Hz, not none
    imu = during[-1].health["imu"]
    assert imu.state in (HealthState.SUSPECT, HealthState.FAILED) and "timeout" in imu.flags


# -- reboots, clock jumps ------------------------------------------------------------

def test_autopilot_reboot_keeps_time_monotonic_and_outputs_resume(flight):
    samples = flight(14.0)
    cut = next(i for i, s in enumerate(samples) if s.time_s >= T0 + 6.0)
    # the autopilot reboots: its clock restarts near 0.5 s, receive time runs on (+3 s outage)
    first_after = samples[cut].time_s
    rebooted = samples[:cut] + [shift(s, dt=0.5 - first_after if math.isfinite(s.time_s) else 0.0,
                                      dlog=3.0) for s in samples[cut:]]
    chain, snaps = run(rebooted)
    check_outputs(chain, snaps, len(rebooted))
    assert chain.aligner.counters["autopilot_reboot"] == 1
    before = [s for s in snaps if s.time_s < T0 + 6.0]
    after = [s for s in snaps if s.time_s > T0 + 7.0]
    assert len(after) > 0.8 * len(before) * (8.0 / 6.0) * 0.8  # outputs resume at the old rate
    assert roll_ok_fraction(after) > 0.8


def test_duplicated_messages_give_exactly_the_clean_outputs(flight):
    clean = flight(10.0)
    rng = random.Random(5)
    messy = []
    for s in clean:
        messy.append(s)
        if rng.random() < 0.2:
            messy.append(s)  # duplicated (a retransmitting radio, a looped router)
    _, want = run(clean)
    chain, got = run(messy)
    check_outputs(chain, got, len(messy))
    assert chain.aligner.counters["duplicate"] == len(messy) - len(clean)
    assert [s.time_s for s in got] == [s.time_s for s in want]
    assert [dict(s.values) for s in got] == [dict(s.values) for s in want]


def test_reordered_messages_come_out_in_order_with_the_clean_epochs(flight):
    clean = flight(10.0)
    messy = list(clean)
    for i in range(0, len(messy) - 1, 3):  # neighbours swapped: reordered by < 50 ms
        if abs(messy[i].log_time_s - messy[i + 1].log_time_s) < 0.05:
            messy[i], messy[i + 1] = messy[i + 1], messy[i]
    assert messy != clean
    _, want = run(clean)
    chain, got = run(messy)
    check_outputs(chain, got, len(messy))
    assert chain.aligner.counters.get("late", 0) == 0  # all within the reorder window
    assert abs(len(got) - len(want)) <= 2
    assert roll_ok_fraction(got) > 0.95


def _tlog_with_stamps(path, seconds, stamp):
    """A level flight whose receive stamps are rewritten by ``stamp(i, t)``."""
    clean = level_flight(path.with_suffix(".clean.tlog"), seconds=seconds, roll_deg=ROLL_DEG)
    data, out, i, k = clean.read_bytes(), bytearray(), 0, 0
    while i < len(data):
        (us,) = __import__("struct").unpack(">Q", data[i:i + 8])
        end = i + 8 + 12 + data[i + 9]
        out += __import__("struct").pack(">Q", int(stamp(k, us * 1e-6) * 1e6)) + data[i + 8:end]
        i, k = end, k + 1
    path.write_bytes(bytes(out))
    return path


def _log_times(out):
    import csv

    with open(out / "estimates.csv", newline="") as f:
        return [(float(r["time_boot_s"]), float(r["log_time_s"])) for r in csv.DictReader(f)]


def test_one_garbage_receive_stamp_does_not_freeze_receive_time(tmp_path):
    # Regression: one stamp 1000 s ahead used to become "the" receive clock, so every
    # later stamp was "garbage" (frozen log time, spurious reboots) to the end.
    path = _tlog_with_stamps(tmp_path / "stray.tlog", 10.0,
                             lambda k, t: t + 1000.0 if k == 300 else t)
    summary = replay_log(path, tmp_path / "o")
    tb = summary["pipeline"]["timebase"]
    assert tb.get("autopilot_reboot", 0) == 0 and tb.get("bad_log_time", 0) <= 2
    rows = _log_times(tmp_path / "o")
    steps = [b[1] - a[1] for a, b in zip(rows, rows[1:])]
    assert max(steps) < 1.0 and min(steps) > -1.0  # the receive time keeps moving with the data
    assert rows[-1][1] - rows[0][1] == pytest.approx(rows[-1][0] - rows[0][0], abs=0.2)


def test_receive_clock_step_between_sessions_is_followed(tmp_path):
    # Two sessions in one file: the receive clock steps +2 h at the middle and stays.
    path = _tlog_with_stamps(tmp_path / "step.tlog", 10.0, lambda k, t: t + (7200.0 if k >= 400 else 0))
    summary = replay_log(path, tmp_path / "o")
    tb = summary["pipeline"]["timebase"]
    assert tb.get("log_clock_step", 0) == 1 and tb.get("autopilot_reboot", 0) == 0
    assert tb.get("bad_log_time", 0) <= 3
    rows = _log_times(tmp_path / "o")
    assert rows[-1][1] - rows[0][1] > 7200  # the new clock is followed, not frozen
    times = [r[0] for r in rows]
    assert times[-1] - times[0] == pytest.approx(10.0, abs=0.3)  # autopilot time undisturbed


def test_stray_dataflash_time_is_an_outlier_not_a_reboot():
    # Regression (found fuzzing .bin files): in DataFlash the receive time comes from
    # TimeUS too, so a corrupt TimeUS moves both clocks together; the offset test alone
    # took it, the rest of the log then looked older and was called a reboot.
    aligner, out = TimeAligner(), []
    for i in range(60):
        t = 5.0 + 0.1 * i
        if i == 20:
            t = 1331.2  # one record's TimeUS shifted by a byte
        out += aligner.push(ImuSample(t, t, (0.0, 0.0, -9.8), (0.0, 0.0, 0.0), 0, "IMU"))
    out += aligner.flush()
    assert aligner.counters.get("autopilot_reboot", 0) == 0
    assert aligner.counters["time_outlier"] == 1 and len(out) == 59
    assert max(s.time_s for s in out) < 11.0


# -- everything at once --------------------------------------------------------------

@st.composite
def faulty_stream(draw, base):
    samples = list(base)
    rng = random.Random(draw(st.integers(0, 2**32 - 1)))
    if draw(st.booleans()):  # drop a random fraction
        keep = draw(st.floats(0.3, 1.0))
        samples = [s for s in samples if rng.random() < keep]
    if draw(st.booleans()):  # stall + flood one stream
        kind = draw(st.sampled_from([ImuSample, GpsSample, AttitudeSample]))
        start = draw(st.floats(0.0, 5.0))
        samples, _ = stall_then_flood(samples, is_(kind), start, start + draw(st.floats(0.1, 4.0)))
    if draw(st.booleans()) and samples:  # reboot
        cut = rng.randrange(len(samples))
        samples = samples[:cut] + [shift(s, dt=-samples[cut].time_s + 0.2 if math.isfinite(
            samples[cut].time_s) else 0.0) for s in samples[cut:]]
    for _ in range(draw(st.integers(0, 20))):  # duplicates, swaps, garbage stamps
        if len(samples) < 2:
            break
        i = rng.randrange(len(samples) - 1)
        op = draw(st.sampled_from(["dup", "swap", "stamp", "nan_stamp", "time_nan"]))
        if op == "dup":
            samples.insert(i, samples[i])
        elif op == "swap":
            samples[i], samples[i + 1] = samples[i + 1], samples[i]
        elif op == "stamp":
            samples[i] = shift(samples[i], dlog=draw(st.floats(-1e4, 1e4)))
        elif op == "nan_stamp":
            samples[i] = dataclasses.replace(samples[i], log_time_s=math.nan)
        else:
            samples[i] = dataclasses.replace(samples[i], time_s=math.nan)
    return samples


_BASE = []


@settings(max_examples=12, deadline=None)
@given(st.data())
def test_any_mix_of_timing_faults_keeps_outputs_finite_and_ordered(data):
    if not _BASE:
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            _BASE.extend(_flight(6.0, tmp))
    samples = data.draw(faulty_stream(_BASE))
    logging.disable(logging.WARNING)
    try:
        chain, snaps = run(samples)
    finally:
        logging.disable(logging.NOTSET)
    check_outputs(chain, snaps, len(samples))
