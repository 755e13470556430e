"""Real logs perturbed as the field delivers them (issues 13/14, benchmarks/bench_robust.py):
each test derives a variant of a real log at run time (companion.testing.perturb),
replays it through the real decoder and sample chain, and checks what the fix
behind it promises. Before the fixes: a 2-10 s dropout of all telemetry failed
every sensor and (over 5 s) counted an autopilot reboot that moved all later output
time back; GPS arriving 100-300 ms late timed the GPS out; a tlog with every frame
twice failed the baro (VFR_HUD "stuck")."""

import random

import pytest

from companion.chain import SampleChain
from companion.config import load_config
from companion.samples import GpsSample, ImuSample
from companion.testing import perturb as P
from mavlink_bridge.decode import Decoder
from mavlink_bridge.logs import open_log
from real_data import ALFA_2HZ_DIR, ALFA_TLOG, replay_tlog, require

SHORT_2HZ = ALFA_2HZ_DIR / "alfa_no_failure__2018-09-11-14-41-38.tlog"


def replay(path):
    """(chain, snapshots, decoder) of a tlog through the project's decoder and chain."""
    chain = SampleChain(load_config())
    snaps, decoder = replay_tlog(path, chain)
    return chain, snaps, decoder


def events(snaps, state=None, sensor=None):
    return [e for s in snaps for e in s.events
            if (state is None or e.state == state) and (sensor is None or e.sensor == sensor)]


def variant(tmp_path, src, transform, name="variant"):
    return P.write_tlog(transform(P.read_frames(require(src))), tmp_path / f"{name}.tlog")


@pytest.mark.parametrize("src", [SHORT_2HZ, ALFA_TLOG], ids=["alfa_2hz", "alfa_10hz"])
def test_dropouts_of_all_telemetry_are_a_link_event_not_sensor_failures(tmp_path, src):
    windows = [(0.25, 2.0), (0.5, 6.0)]
    path = variant(tmp_path, src, lambda f: P.dropouts(f, windows))
    chain, snaps, _ = replay(path)
    assert events(snaps, "failed") == [] and events(snaps, "suspect") == []
    gaps = events(snaps, "dropout", "link")
    assert len(gaps) == 2, [e.reason for e in gaps]
    assert [round(e.extra["end_s"] - e.extra["start_s"]) for e in gaps] == [2, 6]
    tb = chain.aligner.to_dict()
    assert "autopilot_reboot" not in tb  # the 6 s gap was counted as one
    # ... so output time is still the autopilot's own (the false reboot moved it back)
    last_imu = max(s.time_s for s in _decoded(path) if isinstance(s, ImuSample))
    assert abs(snaps[-1].time_s - last_imu) < 0.5
    # the virtual attitude is there again right after each gap
    for e in gaps:
        after = [s for s in snaps if e.extra["end_s"] + 1.0 < s.time_s < e.extra["end_s"] + 3.0]
        assert after and all(s.values.get("roll") is not None for s in after)


def test_a_stream_lost_at_a_dropout_still_times_out(tmp_path):
    # the dropout credits each stream's silence with the gap, not with forever: GPS
    # that never comes back after the 2 s gap is failed after its own timeout
    def cut(frames):
        frames = P.dropouts(frames, [(0.3, 2.0)])
        t0, t1 = P.span(frames)
        return [f for f in frames if not (f.kind in P.GPS_TYPES and f.t > t0 + 0.3 * (t1 - t0))]

    chain, snaps, _ = replay(variant(tmp_path, ALFA_TLOG, cut))
    gap = events(snaps, "dropout", "link")
    gps = events(snaps, "failed", "gps")
    assert len(gap) == 1 and gps, events(snaps, "failed")
    assert "no gps data" in gps[0].reason
    assert 0.0 < gps[0].time_s - gap[0].extra["end_s"] < 1.5


@pytest.mark.parametrize("late_s", [0.1, 0.3])
def test_gps_arriving_late_is_late_not_silent(tmp_path, late_s):
    # silence was counted from the fix's own time: 0.3 s late + the link's own
    # 0.42 s gaps > the 5 Hz GPS's 0.6 s timeout
    rng = random.Random(5)
    path = variant(tmp_path, ALFA_TLOG, lambda f: P.streams_late(f, rng, P.GPS_TYPES, late_s, late_s))
    chain, snaps, _ = replay(path)
    assert events(snaps, "failed") == [] and events(snaps, "suspect") == []  # was: 5 x gps failed
    assert all(s.health["gps"].state.value == "ok" for s in snaps[len(snaps) // 10:])


def test_every_frame_twice_gives_the_clean_replay(tmp_path):
    rng = random.Random(7)
    path = variant(tmp_path, ALFA_TLOG, lambda f: P.duplicated(f, rng))
    chain, snaps, decoder = replay(path)
    _, clean, clean_decoder = replay(require(ALFA_TLOG))
    assert events(snaps, "failed") == []  # was: baro (VFR_HUD) stuck
    stats = decoder.stats.to_dict()
    copies = clean_decoder.stats.used + sum(clean_decoder.stats.skipped.values()) + \
        sum(clean_decoder.stats.rejected.values())
    # (a handful next to the log's own garbage time stamps are not within 0.5 s of
    # their original's receive time as pymavlink reports it; the time base drops
    # the timed ones among those as repeats)
    assert 0.995 * copies <= stats["duplicate_frames"] <= copies
    assert len(snaps) == len(clean)
    same = sum(a.time_s == b.time_s and a.values == b.values for a, b in zip(snaps, clean))
    assert same >= 0.97 * len(clean)  # 1309 of 1324 here


def test_untimed_gps_after_a_dropout_keeps_its_receive_time(tmp_path):
    # GPS_RAW_INT (ArduPilot: time_usec is UTC, so untimed) arriving first after a
    # 2 s gap was clamped to the newest time from before the gap: a 40 m "jump"
    path = variant(tmp_path, SHORT_2HZ, lambda f: P.dropouts(f, [(0.5, 2.0)]))
    chain, snaps, _ = replay(path)
    fixes = [s for s in _aligned(path) if isinstance(s, GpsSample) and s.source == "GPS_RAW_INT"]
    steps = [(b.time_s - a.time_s, b.log_time_s - a.log_time_s) for a, b in zip(fixes, fixes[1:])]
    gap = max(steps, key=lambda st: st[1])
    assert gap[1] > 2.0 and abs(gap[0] - gap[1]) < 0.3
    assert events(snaps, "failed", "gps") == []


def _decoded(path):
    decoder, out = Decoder(), []
    source = open_log(path)
    for msg, log_time in source:
        out.extend(decoder.decode(msg, log_time))
    source.close()
    return out


def _aligned(path):
    chain = SampleChain(load_config())
    out = []
    for s in _decoded(path):
        out.extend(chain.aligner.push(s))
    return out + chain.aligner.flush()


@pytest.mark.parametrize("imu_hz", [4.0, 2.0])
def test_ahrs_at_1hz_does_not_fail_it_through_the_compass_rotation_check(tmp_path, imu_hz):
    # the 10 Hz log at GCS stream rates: IMUs 4 (2) Hz, GPS and ATTITUDE/AHRS2/AHRS3 1 Hz.
    # mag~ahrs_rotation held each 1 Hz AHRS rate for up to 0.5 s in roll-ins and
    # failed the AHRS (5.2σ); with the rates interpolated it was still 'suspect' twice
    # at 4 Hz and 'failed' at 2 Hz (4.7-5.3σ): the interpolation's own error, Δω
    # between AHRS samples, is now the check's reported σ (checks_mag.py ``_step``)
    rates = dict({k: imu_hz for k in P.IMU_TYPES},
                 **{k: 1.0 for k in P.GPS_TYPES + ("ATTITUDE", "AHRS2", "AHRS3")})
    chain, snaps, _ = replay(variant(tmp_path, ALFA_TLOG, lambda f: P.thinned(f, rates)))
    assert events(snaps, "failed") == []
    assert events(snaps, "suspect", "ahrs") == []
    ran = [s for s in snaps if s.diagnostics["health_checks"].get("mag~ahrs_rotation")
           and s.diagnostics["health_checks"]["mag~ahrs_rotation"].available]
    assert len(ran) > 0.5 * len(snaps)  # the check still runs at 1 Hz AHRS


def test_the_rate_interpolation_sigma_keeps_the_compass_rotation_check_sharp():
    # the unthinned 10 Hz log (compass 10 Hz, ATTITUDE 2.5 Hz) with a 20 µT compass
    # bias: the check's max |z| was 7.25 before its interpolation σ, 0.75 with a first
    # version that added that σ linearly over every compass sample (review18)
    from companion.inject import parse_injections

    snaps, _ = replay_tlog(require(ALFA_TLOG), SampleChain(None, parse_injections(["mag:bias=20@60"])))
    zs = [abs(c.z) for s in snaps for c in [s.diagnostics["health_checks"].get("mag~ahrs_rotation")]
          if c is not None and c.available and c.z is not None]
    assert max(zs) >= 5.0, max(zs)


def test_copter_at_rest_built_from_the_real_log_raises_no_alarm(tmp_path):
    # the real log's messages re-packed as a multicopter on the ground: HEARTBEAT
    # type 2, every stream at 1-3 Hz with jittered gaps, the IMU held level with the
    # real IMU's noise, pressure and position constant (a quantised sensor at rest)
    rng = random.Random(3)
    path = variant(tmp_path, ALFA_TLOG, lambda f: P.copter_at_rest(f, rng, duration_s=200.0))
    chain, snaps, _ = replay(path)
    assert snaps[-1].time_s - snaps[0].time_s > 180
    assert events(snaps, "failed") == [] and events(snaps, "suspect") == []
    link = events(snaps, "low_rate", "link")
    assert len(link) == 1  # the slow link, reported once as such
    assert snaps[-1].diagnostics["health_models"]["mav_type"] == 2
    assert snaps[-1].health["baro"].state.value == "ok"  # constant at rest is not stuck
    assert sum(s.values.get("roll") is not None for s in snaps) > 0.9 * len(snaps)


def _recorded_attitude(path):
    """(t, roll, pitch) of the *original* log's ATTITUDE (the reference a thinned
    or re-sorted variant is scored against), rad."""
    rows = sorted((f.msg.time_boot_ms * 1e-3, f.msg.roll, f.msg.pitch)
                  for f in P.read_frames(path) if f.kind == "ATTITUDE")
    return [r[0] for r in rows], [r[1] for r in rows], [r[2] for r in rows]


def _roll_rms_after_loss_deg(path, ref, key="roll"):
    """Virtual (or ``key``) roll RMS against ``ref`` from the AHRS loss at 30 % of
    the IMU span + 5 s, as bench_robust scores it, and the share of rows with a value."""
    import math

    import numpy as np

    from companion.inject import parse_injections

    imu = [s.time_s for s in _decoded(path) if isinstance(s, ImuSample)]
    loss = round(0.3 * (max(imu) - min(imu)), 1)
    chain = SampleChain(load_config(), parse_injections([f"ahrs:loss@{loss}"]))
    snaps, _ = replay_tlog(path, chain)
    t0 = snaps[0].time_s
    rows = [s for s in snaps if s.time_s - t0 >= loss + 5.0 and ref[0][0] <= s.time_s <= ref[0][-1]]
    have = [s for s in rows if s.values.get(key) is not None]
    err = [math.remainder(s.values[key] - float(np.interp(s.time_s, ref[0], ref[1])), 2 * math.pi)
           for s in have]
    return math.degrees(math.sqrt(sum(e * e for e in err) / len(err))), len(have) / len(rows)


def test_imu_2hz_with_1hz_gps_and_attitude_keeps_the_ekf_roll(tmp_path):
    # the 10 Hz log at 2 Hz IMU, 1 Hz GPS/ATTITUDE, AHRS lost at 30 %: the EKF cell was
    # empty at every epoch 0.5-0.6 s after an IMU sample ([ekf] max_output_age_s was
    # the interval itself) and §2.5's roll from a 2 Hz compass heading rate (26-45°
    # off, σ 1-4°) took the output: virtual roll 14.07° RMS with the EKF alone at
    # 3.9°. Now the age limit follows the IMU interval and §2.5's σ carries its lag
    # and its rate beyond the gyro's turn rate: 4.04°
    rates = dict({k: 2.0 for k in P.IMU_TYPES}, **{k: 1.0 for k in P.GPS_TYPES + ("ATTITUDE", "AHRS2", "AHRS3")})
    path = variant(tmp_path, ALFA_TLOG, lambda f: P.thinned(f, rates))
    ref = _recorded_attitude(require(ALFA_TLOG))
    virtual, share = _roll_rms_after_loss_deg(path, ref)
    ekf, ekf_share = _roll_rms_after_loss_deg(path, ref, "ekf_roll")
    assert share > 0.99 and ekf_share > 0.99  # was 0.96 / 0.88
    assert virtual < 5.5 and virtual < 1.2 * ekf, (virtual, ekf)


def test_frames_resorted_within_their_stream_are_reordered_not_dropped(tmp_path):
    # frames re-sorted by ±150 ms receive-time jitter (a link that is not FIFO per
    # stream): released on arrival, every sample older than its stream's newest was
    # dropped, 1718 of the 10 Hz log's 2648 IMU samples ('late'): virtual roll 1.59°
    # after the AHRS loss against 1.12° clean. The time base now adopts its 0.3 s
    # reorder window at the first disorder
    rng = random.Random(11)
    path = variant(tmp_path, ALFA_TLOG, lambda f: P.jitter(f, rng, 0.15, reorder=True))
    tb = SampleChain(load_config())
    for s in _decoded(path):
        tb.aligner.push(s)
    tb.aligner.flush()
    counters = tb.aligner.to_dict()
    assert counters.get("reorder_adopted") == 1 and counters.get("late", 0) < 60, counters
    ref = _recorded_attitude(require(ALFA_TLOG))
    resorted, share = _roll_rms_after_loss_deg(path, ref)
    clean, _ = _roll_rms_after_loss_deg(require(ALFA_TLOG), ref)
    assert share > 0.99 and resorted < clean + 0.2, (resorted, clean)
