"""The core's two rates (issue 15 item 1): a fast path per primary-IMU epoch (EKF →
virtual attitude → ATTITUDE) and a slow path at ``[core] slow_rate_hz`` (estimators,
health, snapshots → CSV/Zenoh/NAMED_VALUE). On a real JSBSim flight at 50 Hz with the
autopilot's AHRS lost half-way (so the virtual attitude comes from the EKF and the
estimators, not passed through from the AHRS), against the same flight with every epoch
slow (``slow_rate_hz = output_max_rate_hz``: the single-rate core of before)."""

from __future__ import annotations

import math
import socket

import numpy as np
import pytest

from companion.chain import SampleChain
from companion.config import ConfigError, config_from_mapping
from companion.inject import parse_injections
from companion.physics import wrap_pi
from companion.samples import ImuSample
from companion.sim import simulate

LOSS_AT_S = 35.0


def _samples(path):
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log

    source, decoder = open_log(path), Decoder()
    samples = [s for m, t in source for s in decoder.decode(m, t)]
    source.close()
    return samples


def _run(samples, slow_rate_hz, estimators=None):
    raw = {"core": {"slow_rate_hz": slow_rate_hz}}
    if estimators:
        raw["estimators"] = estimators
    fast, modes = [], []
    chain = SampleChain(config_from_mapping(raw), parse_injections([f"ahrs:loss@{LOSS_AT_S}"]))
    predictor = chain.core.components[2].predictor

    def on_fast(out):
        fast.append(out)
        modes.append(predictor.modes)

    chain.core.on_fast = on_fast
    snaps = []
    for sample in samples:
        snaps.extend(chain.push(sample))
    snaps.extend(chain.flush())
    chain.loss_at_s = chain.injector.log_start_s() + LOSS_AT_S  # autopilot time
    return chain, snaps, fast, modes


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    out = tmp_path_factory.mktemp("rates") / "turns.tlog"
    result = simulate("turns_calm", duration_s=70.0, seed=5, out_path=out)
    return _samples(result.tlog_path)


@pytest.fixture(scope="module")
def runs(flight):
    return {"two": _run(flight, 10.0), "all_slow": _run(flight, 50.0)}


def _angle_diff_deg(a, b):
    return abs(math.degrees(wrap_pi(a - b)))


def test_attitude_at_every_imu_epoch_snapshots_at_the_slow_rate(flight, runs):
    chain, snaps, fast, _ = runs["two"]
    imu = [s for s in flight if isinstance(s, ImuSample) and s.instance == 0]
    # every epoch gives a fast output; epochs follow the 50 Hz IMU (<= output_max_rate_hz)
    assert len(fast) == chain.core.epochs + chain.core.fast_epochs
    assert len(fast) >= 0.97 * len(imu)
    assert len(snaps) == chain.core.epochs == sum(f.slow for f in fast)
    span = snaps[-1].time_s - snaps[0].time_s
    assert 9.8 <= (len(snaps) - 1) / span <= 10.2  # 10 Hz rows
    # one per 0.1 s slot, none doubled: at the IMU sample nearest to the slot (the first
    # snapshot is an IMU-silent epoch, from the samples that came before the IMU)
    gaps = np.diff([s.time_s for s in snaps[1:]])
    assert gaps.max() < 0.125 and gaps.min() > 0.075, (gaps.min(), gaps.max())
    # a slow epoch's fast output is that snapshot's virtual attitude
    slow = {f.time_s: f for f in fast if f.slow}
    for snap in snaps[::25]:
        assert slow[snap.time_s].values["roll"] == snap.values["roll"]
    # the all-slow configuration: a snapshot at every epoch, as before the split
    chain1, snaps1, fast1, _ = runs["all_slow"]
    assert chain1.core.fast_epochs == 0 and len(snaps1) == len(fast1) == len(fast)


def test_slow_path_matches_the_all_slow_core(runs):
    chain, snaps, _, _ = runs["two"]
    _, snaps1, _, _ = runs["all_slow"]
    at = {s.time_s: s for s in snaps1}
    common = [s for s in snaps if s.time_s in at]
    assert len(common) == len(snaps)  # the slow epochs are a subset of the 50 Hz ones
    for axis, bound_rms, bound_max in (("roll", 0.3, 2.0), ("pitch", 0.3, 2.0),
                                       ("heading", 0.5, 3.0)):
        err = [_angle_diff_deg(s.values[axis], at[s.time_s].values[axis]) for s in common
               if s.values[axis] is not None and at[s.time_s].values[axis] is not None]
        assert len(err) > 0.9 * len(common), axis
        rms = math.sqrt(sum(e * e for e in err) / len(err))
        assert rms < bound_rms and max(err) < bound_max, (axis, rms, max(err))
    # health: the same verdicts (the AHRS loss is seen in both)
    states = [(s.health["ahrs"].state, at[s.time_s].health["ahrs"].state) for s in common]
    assert sum(a == b for a, b in states) >= 0.98 * len(states)
    assert states[-1][0] == states[-1][1] and states[-1][0].value in ("failed", "absent")
    sources = [s.labels.get("roll_source") for s in common if s.time_s > chain.loss_at_s + 3.0]
    assert sources and "ahrs" not in sources


def test_fast_output_between_slow_epochs_tracks_the_all_slow_core(runs):
    chain, _, fast, modes = runs["two"]
    _, snaps1, _, _ = runs["all_slow"]
    at = {s.time_s: s for s in snaps1}
    between = [(f, m) for f, m in zip(fast, modes) if not f.slow and f.time_s in at]
    assert len(between) > 0.7 * len(fast)
    # the AHRS passed through before the loss; the EKF (alone or blended) after it
    assert {m[0] for _, m in between} >= {"ahrs"}
    assert {m[0] for f, m in between if f.time_s > chain.loss_at_s + 3.0} <= {"ekf", "predict"}
    err = [_angle_diff_deg(f.values["roll"], at[f.time_s].values["roll"]) for f, _ in between
           if f.values["roll"] is not None and at[f.time_s].values["roll"] is not None]
    rms = math.sqrt(sum(e * e for e in err) / len(err))
    assert rms < 0.3 and max(err) < 2.0, (rms, max(err))


def test_predictor_carries_an_estimator_forward_with_the_gyro(flight):
    # without the EKF among the roll/pitch providers the estimators (or their blend)
    # are selected after the loss: between slow epochs the output is the last slow
    # value carried forward by the gyro (eq. 1), compared with the all-slow core
    no_ekf = {"roll_providers": ["ahrs", "roll_track_rate", "roll_yaw_rate", "roll_gravity"],
              "pitch_providers": ["ahrs", "pitch_fpa_aoa", "pitch_accel", "pitch_gravity"]}
    chain, _, fast, modes = _run(flight, 10.0, no_ekf)
    _, snaps1, _, _ = _run(flight, 50.0, no_ekf)
    at = {s.time_s: s for s in snaps1}
    after = [(f, m) for f, m in zip(fast, modes)
             if not f.slow and f.time_s > chain.loss_at_s + 3.0 and f.time_s in at]
    predicted = [f for f, m in after if m[0] == "predict" and f.values["roll"] is not None
                 and at[f.time_s].values["roll"] is not None]
    assert len(predicted) > 0.5 * len(after)
    err = [_angle_diff_deg(f.values["roll"], at[f.time_s].values["roll"]) for f in predicted]
    rms = math.sqrt(sum(e * e for e in err) / len(err))
    # the all-slow core recomputes the (noisy) estimators at 50 Hz; the predictor holds
    # the 10 Hz value and adds the gyro's increment, so they differ by estimator noise
    assert rms < 1.5, rms


@pytest.mark.parametrize("value", [0, -1.0, float("nan"), 60.0])
def test_slow_rate_is_validated(value):
    with pytest.raises(ConfigError, match="slow_rate_hz"):
        config_from_mapping({"core": {"slow_rate_hz": value}})


def test_slow_rate_may_equal_the_fast_cap():
    cfg = config_from_mapping({"core": {"slow_rate_hz": 20, "output_max_rate_hz": 20}})
    assert cfg.core.slow_rate_hz == 20.0
    assert config_from_mapping({}).core.slow_rate_hz == 10.0
    # a config from before the two rates, with a cap below the default slow rate, stays valid
    old = {"core": {"output_max_rate_hz": 5, "output_min_rate_hz": 5}}
    assert config_from_mapping(old).core.slow_rate_hz == 5.0


def test_engine_sends_attitude_per_imu_epoch_and_values_at_the_slow_rate(flight):
    """Real MAVLink out: the service engine over a UDP loopback link, the flight's
    samples in; ATTITUDE comes at the IMU rate, COMPANION_SNAPSHOT as before."""
    import dataclasses

    from pymavlink import mavutil

    from companion.config import load_config
    from companion.service.engine import Engine
    from mavlink_bridge.link import MavLink

    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    cfg = load_config()
    # attitude_rate_hz above the IMU rate: the service's own limiter (10 % slack) would
    # drop some samples of this jittered 50 Hz IMU; here the core's cadence is tested
    cfg = dataclasses.replace(cfg, service=dataclasses.replace(
        cfg.service, attitude_output="always", attitude_rate_hz=100.0))
    link = MavLink(f"udpout:127.0.0.1:{rx.getsockname()[1]}")
    engine = Engine(cfg, link=link)
    engine.set_identity(1)
    t0 = flight[0].time_s
    window = [s for s in flight if t0 + 20.0 <= s.time_s < t0 + 30.0]
    counts = {}
    parser = mavutil.mavlink.MAVLink(None)

    def drain(timeout):
        rx.settimeout(timeout)
        while True:
            try:
                data = rx.recv(65535)
            except (socket.timeout, BlockingIOError):
                return
            for msg in parser.parse_buffer(data) or ():
                counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1

    try:
        for sample in window:
            engine.on_samples([sample], now=sample.time_s)
            drain(0.0)
        drain(0.3)
    finally:
        engine.close()
        link.close()
        rx.close()
    imu = sum(1 for s in window if isinstance(s, ImuSample) and s.instance == 0)
    core = engine.chain.core
    sent = counts.get("ATTITUDE", 0)
    assert imu >= 450  # 10 s of the 50 Hz IMU
    assert sent == engine.counters["attitude_sent"]
    assert sent >= 0.9 * imu  # 50 Hz, not the 10 Hz slow rate
    assert sent <= core.epochs + core.fast_epochs
    assert 0 < engine.snapshots <= 0.25 * sent  # snapshots at 10 Hz


def test_a_failing_fast_sink_is_counted_and_loses_no_snapshot(flight):
    def broken(out):
        raise OSError("link gone")

    chain = SampleChain(config_from_mapping({}), on_fast=broken)
    snaps = [snap for sample in flight[:3000] for snap in chain.push(sample)]
    assert len(snaps) == chain.core.epochs > 10
    assert chain.core.errors["on_fast: OSError"] == chain.core.epochs + chain.core.fast_epochs
