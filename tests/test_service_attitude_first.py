"""A slow epoch's ATTITUDE leaves before the slow epoch's work (issue 15: its latency).

The service's :class:`Engine` on a real MAVLink ``udpin`` link over UDP loopback, fed
the frames of a real JSBSim flight (50 Hz IMU, the autopilot's AHRS lost part-way, so
the virtual attitude comes from the EKF and the estimators) by an autopilot stand-in
socket, one frame at a time. At the start of every slow epoch (the pre-filter's epoch,
the first slow component) the stand-in's socket must already hold our ATTITUDE stamped
with that epoch's IMU sample; its values are the fast path's at that sample (those of
a chain driven alike in process with ``Core.fast_before_slow``), not the slow epoch's,
and the snapshots are exactly those of a replay (no fast-path sink at all). With an IMU
slower than twice the slow rate (the real 10 Hz log) every epoch is slow and the slow
epoch's own values go out, after the frontend's epoch, before the health monitor's; so
they do at the epochs the other streams make while the IMU is silent.
"""

from __future__ import annotations

import dataclasses
import math
import socket

import pytest

from companion.chain import SampleChain
from companion.config import load_config
from companion.inject import parse_injections
from companion.samples import ImuSample
from companion.sim import simulate


def _frames(path):
    """(receive time, frame bytes) of every MAVLink record of a tlog."""
    from mavlink_bridge.logs import open_log

    source = open_log(path)
    out = [(t, bytes(msg._msgbuf)) for msg, t in source if getattr(msg, "_msgbuf", None)]
    source.close()
    return out


def _config():
    cfg = load_config()
    return dataclasses.replace(cfg, service=dataclasses.replace(
        cfg.service, attitude_output="always", attitude_rate_hz=1000.0, request_streams=False))


class _Autopilot:
    """The stand-in: sends frames to the engine's udpin port, reads our ATTITUDE back."""

    def __init__(self, port: int):
        from mavlink_bridge import dialect

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.dest = ("127.0.0.1", port)
        self.rx = dialect.mavlink.MAVLink(None)
        #: time_boot_ms -> (roll, pitch, yaw) of our ATTITUDE frames received so far
        self.attitudes = {}

    def poll(self) -> None:
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except BlockingIOError:
                return
            for msg in self.rx.parse_buffer(data) or []:
                if msg.get_type() == "ATTITUDE" and msg.get_srcComponent() == 191:
                    self.attitudes[msg.time_boot_ms] = (msg.roll, msg.pitch, msg.yaw)


def _run_engine(frames, inject):
    """Every frame over loopback into the Engine; per slow epoch: (time, ATTITUDE held
    by the stand-in's socket when the slow epoch started, or None); the snapshots; the
    samples the engine decoded (what its chain was fed, for the references)."""
    from companion.service.engine import Engine
    from mavlink_bridge.link import MavLink

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    link = MavLink(f"udpin:127.0.0.1:{port}")
    ap = _Autopilot(port)
    engine = Engine(_config(), link=link, injections=parse_injections([inject]))
    seen, snaps, decoded = [], [], []
    engine.on_snapshot = lambda snap, now: snaps.append(snap)
    on_samples = engine.on_samples

    def record(samples, now):
        decoded.extend(samples)
        on_samples(samples, now)

    engine.on_samples = record

    def watch(core):
        prefilter = core.components[0]
        assert prefilter.name == "prefilter"
        epoch = prefilter.epoch

        def first_slow_work(frame):
            ap.poll()  # what the stand-in holds now, before any slow work of this epoch
            seen.append((frame.time_s, ap.attitudes.get(int(round(frame.time_s * 1e6)) // 1000)))
            epoch(frame)

        prefilter.epoch = first_slow_work

    watch(engine.chain.core)
    try:
        for t, buf in frames:
            ap.sock.sendto(buf, ap.dest)
            got = []
            for _ in range(200):  # loopback: the datagram is there at once
                link.wait_readable(0.05)
                link.read_datagrams(got)
                if got:
                    break
            assert len(got) == 1, "a frame lost on loopback"
            engine.on_message(got[0][0], t)
        assert engine.counters["pipeline_restarts"] == 0  # (watch() wrapped the first chain)
        ap.poll()
        engine.attitudes = ap.attitudes  # everything the stand-in received
    finally:
        ap.sock.close()
        link.close()
        engine.close()
    return seen, snaps, decoded, engine


def _reference(samples, inject, before_slow):
    """The same samples through a chain in process: (FastOutputs by time, snapshots)."""
    chain = SampleChain(_config(), parse_injections([inject]))
    fast = {}
    chain.core.on_fast = lambda out: fast.setdefault(out.time_s, out)
    chain.core.fast_first = True
    chain.core.fast_before_slow = before_slow
    snaps = [snap for sample in samples for snap in chain.push(sample)]
    return fast, snaps, chain


def _replay_snapshots(samples, inject):
    chain = SampleChain(_config(), parse_injections([inject]))
    return [snap for sample in samples for snap in chain.push(sample)]


def _same(a, b):
    assert [(s.time_s, s.values, s.labels, s.health, s.events) for s in a] == \
        [(s.time_s, s.values, s.labels, s.health, s.events) for s in b]


def _f32(x):
    import struct

    return struct.unpack("<f", struct.pack("<f", math.nan if x is None else x))[0]


def _close(att, values):
    roll, pitch, heading = (values.get(k) for k in ("roll", "pitch", "heading"))
    return all(math.isclose(a, _f32(v), abs_tol=1e-6) if v is not None else math.isnan(a)
               for a, v in zip(att, (roll, pitch, heading)))


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    out = tmp_path_factory.mktemp("attfirst") / "turns.tlog"
    return _frames(simulate("turns_calm", duration_s=25.0, seed=7, out_path=out).tlog_path)


def test_slow_epoch_attitude_leaves_first_with_the_fast_path_values(flight):
    inject = "ahrs:loss@12"
    seen, snaps, decoded, engine = _run_engine(flight, inject)
    assert engine.chain.core.fast_before_slow_active()
    fast, ref_snaps, _ = _reference(decoded, inject, True)
    slow_fast, _, _ = _reference(decoded, inject, False)
    assert len(seen) == len(snaps) > 200
    # IMU-driven slow epochs with an attitude to send, after the first IMU sample (its
    # rate unknown there, so the slow epoch's own values went out)
    first_imu = next(x.time_s for x in decoded if isinstance(x, ImuSample))
    assert seen[0][0] == first_imu and seen[0][1] is None
    imu_epochs = [(t, att) for t, att in seen[1:] if t in fast
                  and fast[t].values["roll"] is not None and fast[t].values["pitch"] is not None]
    assert len(imu_epochs) >= len(seen) - 5
    # every one: our ATTITUDE of that IMU sample was on the wire before the slow work
    missing = [t for t, att in imu_epochs if att is None]
    assert not missing, f"{len(missing)} of {len(imu_epochs)} slow epochs: ATTITUDE not out first"
    # its values are the fast path's at that sample (float32 on the wire) ...
    assert all(_close(att, fast[t].values) for t, att in imu_epochs)
    # ... which after the loss differ from the slow epoch's own (estimators/blend carried
    # by the gyro between slow epochs), though by little
    after = [(t, att) for t, att in imu_epochs if t > snaps[0].time_s + 15.0]
    differ = [t for t, att in after if not _close(att, slow_fast[t].values)]
    assert len(differ) > 0.2 * len(after), (len(differ), len(after))
    diffs = [abs(math.degrees(fast[t].values["roll"] - slow_fast[t].values["roll"]))
             for t in differ if fast[t].values["roll"] is not None]
    assert diffs and max(diffs) < 2.0
    # the snapshots: those of the in-process chain and of a replay (no fast-path sink)
    _same(snaps, ref_snaps)
    _same(snaps, _replay_snapshots(decoded, inject))


def test_real_10_hz_log_sends_the_slow_epoch_values_before_health():
    from real_data import ALFA_TLOG, require

    frames = _frames(require(ALFA_TLOG))[:9000]
    inject = "ahrs:loss@60"
    seen, snaps, decoded, engine = _run_engine(frames, inject)
    assert not engine.chain.core.fast_before_slow_active()  # a 10 Hz IMU: every epoch slow
    fast, ref_snaps, _ = _reference(decoded, inject, False)
    assert len(seen) == len(snaps) > 200
    # the slow epoch's own values: not out when its work starts, then sent
    assert all(att is None for t, att in seen)
    _same(snaps, ref_snaps)
    assert all(f.slow for f in fast.values())
    sent = [(engine.attitudes.get(int(round(s.time_s * 1e6)) // 1000), s) for s in snaps
            if s.values.get("roll") is not None and s.values.get("pitch") is not None]
    assert len(sent) > 200 and all(att is not None and _close(att, s.values) for att, s in sent)


def test_epochs_while_the_imu_is_silent_send_their_own_values(flight):
    # the IMU lost for 3 s: slow epochs then come from the other streams at the minimum
    # rate; they answer no IMU sample, so their ATTITUDE is the slow epoch's own
    from mavlink_bridge import dialect
    from mavlink_bridge.decode import Decoder

    decoder, rx = Decoder(), dialect.mavlink.MAVLink(None)
    samples = [s for t, buf in flight
               for msg in rx.parse_buffer(buf) or [] for s in decoder.decode(msg, t)]
    chain = SampleChain(_config(), parse_injections(["ahrs:loss@12", "imu:loss@16:19"]))
    core = chain.core
    fast, snaps = [], []
    core.on_fast = fast.append
    core.fast_first = core.fast_before_slow = True
    for sample in samples:
        snaps.extend(chain.push(sample))
    t0 = chain.injector.log_start_s()
    silent = [s for s in snaps if t0 + 16.3 < s.time_s < t0 + 18.9]  # IMU silent > 0.25 s
    assert len(silent) >= 20  # ~10 Hz over the 3 s
    at = {f.time_s: f for f in fast}
    for snap in silent:
        out = at[snap.time_s]
        assert out.slow and out.labels == snap.labels
        assert out.values == {k: snap.values.get(k) for k in out.values}
    # and around them, the IMU's slow epochs went out ahead as before
    assert core.fast_before_slow_active()
