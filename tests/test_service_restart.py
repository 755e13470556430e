"""A restarted service starts from the data that waited for it (issue 15: restart time).

* Frames of the vehicle that arrived before its first HEARTBEAT (a restarted service
  opens its link before the heavy imports; ArduPilot sends HEARTBEAT at 1 Hz) are held
  and run in order once the HEARTBEAT fixes the vehicle; older than EARLY_HOLD_S they
  are dropped and counted; nothing is sent before the HEARTBEAT.
* An input processed more than STALE_OUTPUT_S after it arrived publishes no ATTITUDE
  (never stale values); the next fresh one does.
* ``companion run`` reads its config and opens its link without the simulator's,
  scipy.stats' or filterpy's imports.

The real 10 Hz ArduPlane log's frames over a real ``udpin`` link on UDP loopback.
"""

from __future__ import annotations

import dataclasses
import logging
import socket
import subprocess
import sys
import time

from companion.config import load_config
from companion.service import engine as engine_module
from companion.service.runtime import status_line
from mavlink_bridge import dialect
from real_data import ALFA_TLOG, require

mavlink = dialect.mavlink
VEHICLE = (1, 1)


def _frames(path, start_s: float, seconds: float):
    """(log time, frame bytes, message) of the log's records from ``start_s`` for ``seconds``."""
    from mavlink_bridge.logs import open_log

    source = open_log(path)
    out, t0 = [], None
    for msg, t in source:
        buf = getattr(msg, "_msgbuf", None)
        if not buf:
            continue
        t0 = t if t0 is None else t0
        if t - t0 < start_s or t - t0 > 1e4:  # (a few records carry a garbage time)
            continue
        if t - t0 > start_s + seconds:
            break
        out.append((t, bytes(buf), msg))
    source.close()
    return out


def _is_vehicle_heartbeat(msg) -> bool:
    return (msg.get_type() == "HEARTBEAT" and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID
            and (msg.get_srcSystem(), msg.get_srcComponent()) == VEHICLE)


def _engine(**service):
    from companion.service.engine import Engine
    from mavlink_bridge.link import MavLink

    cfg = load_config()
    cfg = dataclasses.replace(cfg, service=dataclasses.replace(
        cfg.service, attitude_output="always", request_streams=False, **service))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    link = MavLink(f"udpin:127.0.0.1:{port}")
    return Engine(cfg, link=link), link, ("127.0.0.1", port)


class _Peer:
    """The autopilot stand-in: sends frames to the engine's port, reads what comes back."""

    def __init__(self, dest):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.dest = dest
        self.rx = mavlink.MAVLink(None)

    def send(self, frames) -> None:
        for _, buf, _ in frames:
            self.sock.sendto(buf, self.dest)

    def received(self) -> list:
        time.sleep(0.1)
        out = []
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except BlockingIOError:
                return out
            out.extend(m for m in self.rx.parse_buffer(data) or [] if m.get_srcComponent() == 191)


def _feed(engine, link, clock_now=None) -> int:
    """Read every waiting datagram and hand it to the engine as the runtime does."""
    time.sleep(0.1)  # every datagram sent is in the socket
    batch = []
    link.read_datagrams(batch)
    engine.clock_now = time.monotonic() if clock_now is None else clock_now
    for msg, t_rx in batch:
        engine.on_message(msg, t_rx)
    return len(batch)


def _started_between_heartbeats():
    """4 s of the log from just after a vehicle HEARTBEAT (a service starting then waits
    ~1 s for the next): the frames, the next HEARTBEAT's index, the vehicle's frames
    before it."""
    frames = _frames(require(ALFA_TLOG), 5.0, 4.0)
    first = next(i for i, (_, _, m) in enumerate(frames) if _is_vehicle_heartbeat(m))
    hb = next(i for i, (_, _, m) in enumerate(frames) if i > first and _is_vehicle_heartbeat(m))
    frames = frames[first + 1:]
    hb -= first + 1
    early = [f for f in frames[:hb] if (f[2].get_srcSystem(), f[2].get_srcComponent()) == VEHICLE]
    return frames, hb, early


def test_frames_before_the_first_heartbeat_are_run_once_the_vehicle_is_known():
    frames, hb, early = _started_between_heartbeats()
    # (the log has frames of other components too: those are not the vehicle's)
    assert len(early) > 20  # a second of a 10 Hz log's streams
    engine, link, dest = _engine()
    peer = _Peer(dest)
    try:
        peer.send(frames[:hb])
        _feed(engine, link)
        assert engine.target_component is None and engine.counters["early_frames_used"] == 0
        assert peer.received() == []  # nothing sent before the HEARTBEAT
        peer.send(frames[hb:])
        _feed(engine, link)
        assert engine.target_system == VEHICLE[0]
        assert engine.counters["early_frames_used"] == len(early)
        assert engine.counters["early_frames_expired"] == 0
        # the held frames were decoded: as many samples as a decoder fed every frame of
        # the vehicle from the service's start (before and after the HEARTBEAT) makes
        from mavlink_bridge.decode import Decoder

        reference = Decoder()
        for t, _, m in frames:
            if (m.get_srcSystem(), m.get_srcComponent()) == VEHICLE:
                reference.decode(m, t)
        assert engine.decoder.stats.decoded == reference.stats.decoded
        assert sum(1 for _, _, m in early if m.get_type() == "RAW_IMU") >= 5
        assert engine.counters["attitude_sent"] > 0
        assert [m for m in peer.received() if m.get_type() == "ATTITUDE"]
    finally:
        link.close()
        peer.sock.close()


def test_held_frames_older_than_the_hold_limit_are_dropped_and_counted(monkeypatch):
    frames, hb, early = _started_between_heartbeats()
    monkeypatch.setattr(engine_module, "EARLY_HOLD_S", 0.05)
    engine, link, dest = _engine()
    peer = _Peer(dest)
    try:
        peer.send(frames[:hb])
        _feed(engine, link)
        time.sleep(0.2)  # the held frames age past the (shortened) limit
        peer.send(frames[hb:])
        _feed(engine, link)
        assert engine.target_system == VEHICLE[0]
        assert engine.counters["early_frames_used"] == 0
        assert engine.counters["early_frames_expired"] == len(early)
    finally:
        link.close()
        peer.sock.close()


def test_stale_input_publishes_no_attitude_and_the_next_fresh_one_does(caplog):
    """... and the pause is logged once when it starts and when it ends, and shown in
    the status line (a service that cannot keep up must not look healthy)."""
    caplog.set_level(logging.INFO, logger="companion.service")
    frames = _frames(require(ALFA_TLOG), 5.0, 6.0)
    hb = next(i for i, (_, _, m) in enumerate(frames) if _is_vehicle_heartbeat(m))
    half = hb + (len(frames) - hb) // 2
    engine, link, dest = _engine()
    peer = _Peer(dest)
    try:
        peer.send(frames[hb:half])
        # handed over as if the main loop had been busy for 1 s since they arrived
        _feed(engine, link, clock_now=time.monotonic() + 0.1 + engine_module.STALE_OUTPUT_S + 1.0)
        assert engine.snapshots > 0  # the state moved on
        assert engine.counters["attitude_sent"] == 0
        assert engine.counters["stale_outputs_skipped"] > 0
        assert not [m for m in peer.received() if m.get_type() in ("ATTITUDE", "NAMED_VALUE_FLOAT")]
        assert engine.freshness.paused and "outputs paused" in status_line(engine)
        paused = [r for r in caplog.records if "outputs paused" in r.getMessage()]
        assert len(paused) == 1 and paused[0].levelname == "WARNING"  # once, not per output
        peer.send(frames[half:])
        _feed(engine, link)
        assert engine.counters["attitude_sent"] > 0
        assert [m for m in peer.received() if m.get_type() == "ATTITUDE"]
        assert not engine.freshness.paused and status_line(engine).endswith(": running")
        assert engine.counters["output_pauses"] == 1
        assert any("outputs resumed" in r.getMessage() for r in caplog.records)
    finally:
        link.close()
        peer.sock.close()


def _local_engine():
    cfg = load_config()
    cfg = dataclasses.replace(cfg, service=dataclasses.replace(cfg.service, request_streams=False))
    from companion.service.engine import Engine
    from mavlink_bridge.link import MavLink

    link = MavLink("udpin:127.0.0.1:0")
    return Engine(cfg, link=link), link


def _parsed(encoded, mav):
    return mavlink.MAVLink(None).parse_buffer(bytes(encoded.pack(mav)))[0]


def test_a_held_frame_decodes_as_it_would_live_for_a_px4_autopilot():
    """PX4's RAW_IMU is unscaled: rejected live, and so when it was held before the
    HEARTBEAT that says the autopilot is PX4."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    imu = _parsed(mav.raw_imu_encode(1_000_000, 10, 20, 1000, 1, 2, 3, 0, 0, 0), mav)
    hb = _parsed(mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                                      0, 0, 4), mav)
    for held in (True, False):
        engine, link = _local_engine()
        try:
            t = time.monotonic()
            engine.clock_now = t
            order = [(imu, t - 0.1), (hb, t)] if held else [(hb, t), (imu, t + 0.1)]
            for msg, t_rx in order:
                engine.on_message(msg, t_rx)
            stats = engine.decoder.stats
            assert "RAW_IMU" not in stats.decoded, held
            assert sum(n for k, n in stats.rejected.items() if k.startswith("RAW_IMU")) == 1
        finally:
            link.close()


def test_a_held_command_ack_does_not_answer_the_new_stream_requests():
    """An ack held from before the HEARTBEAT answers the previous process's requests."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    ack = _parsed(mav.command_ack_encode(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                                         mavlink.MAV_RESULT_UNSUPPORTED), mav)
    hb = _parsed(mav.heartbeat_encode(mavlink.MAV_TYPE_FIXED_WING,
                                      mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4), mav)
    engine, link = _local_engine()
    try:
        t = time.monotonic()
        engine.clock_now = t
        engine.on_message(ack, t - 0.1)
        engine.on_message(hb, t)
        assert engine.target_system == 1
        assert engine._acks.refused == 0 and engine._acks.accepted == 0
        assert engine.counters["early_frames_expired"] == 1
    finally:
        link.close()


def test_run_reads_its_config_without_the_simulator_scipy_stats_or_filterpy():
    code = ("import sys\n"
            "from companion.cli import build_parser\n"
            "args = build_parser('run').parse_args(['run', '--mavlink', 'udpin:127.0.0.1:1'])\n"
            "from companion.config import load_config\n"
            "load_config(None)\n"
            "import companion.service.runtime, mavlink_bridge.link\n"
            "heavy = [m for m in ('companion.sim', 'scipy.stats', 'filterpy', 'numba')"
            " if m in sys.modules]\n"
            "assert args._module.__name__ == 'companion.service.cli'\n"
            "print(heavy)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_every_subcommand_still_parses_its_own_options():
    from companion.cli import SUBCOMMANDS, _subcommand, build_parser

    assert _subcommand(["--log-level", "run", "replay", "x.tlog"]) == "replay"
    assert _subcommand(["--help"]) is None
    def subparsers(parser):
        return next(a for a in parser._actions if a.dest == "command").choices

    full = subparsers(build_parser())
    for name in SUBCOMMANDS:
        parser = build_parser(name)
        assert parser.format_help() == build_parser().format_help()  # all listed in --help
        assert subparsers(parser)[name].format_help() == full[name].format_help()
    args = build_parser("replay").parse_args(["replay", "x.tlog", "--out", "o"])
    assert args._module.__name__ == "companion.replay_cli" and args.out == "o"
