"""A stand-in autopilot for testing the service without a vehicle or SITL.

    python3 -m companion.service.fake_autopilot LOG.tlog --to 127.0.0.1:14550
        [--speed X] [--start S] [--duration D] [--drop TYPE@T]... [--pause A:B]
        [--sign-key FILE] [--refuse-intervals] [--report FILE]

Streams a recorded ``.tlog`` at its own pace (times ``--speed``) over UDP to the
service, re-sending each frame's original bytes (``msg.get_msgbuf()``), exactly as
the autopilot sent them. It listens on the same socket for what the service sends
back, answers MAV_CMD_SET_MESSAGE_INTERVAL with a COMMAND_ACK (accepted, or denied
with ``--refuse-intervals``) and writes a JSON report of everything received.

* ``--drop TYPE@T`` stops sending TYPE from T seconds (of log time, from
  ``--start``) on: a sensor failure as the service sees it.
* ``--pause A:B`` sends nothing between A and B seconds: link loss.
* ``--sign-key FILE`` re-encodes every frame as signed MAVLink 2 with that key
  (64 hex characters) instead of sending the original MAVLink 1 bytes.
"""

from __future__ import annotations

import argparse
import json
import signal
import socket
import sys
import time
from collections import Counter
from pathlib import Path


def _parse_drop(text: str):
    mtype, _, t = text.partition("@")
    return mtype.upper(), float(t or 0.0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log")
    ap.add_argument("--to", required=True, help="HOST:PORT of the service's udpin")
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("--start", type=float, default=0.0, help="skip this many seconds of log")
    ap.add_argument("--duration", type=float, default=None, help="stop after this many log seconds")
    ap.add_argument("--drop", action="append", default=[], type=_parse_drop, metavar="TYPE@T")
    ap.add_argument("--pause", default=None, metavar="A:B")
    ap.add_argument("--sign-key", default=None)
    ap.add_argument("--refuse-intervals", action="store_true")
    ap.add_argument("--report", default=None, help="write a JSON report here at the end")
    args = ap.parse_args(argv)
    # SIGTERM ends the stream early but still writes the report (finally below)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))

    from mavlink_bridge import dialect

    mavutil = dialect.use()
    mavlink = dialect.mavlink
    host, port = args.to.rsplit(":", 1)
    dest = (host, int(port))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    rx = mavlink.MAVLink(None)
    rx.robust_parsing = True
    tx = mavlink.MAVLink(None)  # for re-encoding (signing) and our COMMAND_ACKs
    if args.sign_key:
        key = bytes.fromhex(Path(args.sign_key).read_text().strip())
        tx.signing.secret_key = key
        tx.signing.sign_outgoing = True
        tx.signing.link_id = 1
        tx.signing.timestamp = int((time.time() - 1420070400) * 1e5)
        rx.signing.secret_key = key
    pause = tuple(float(x) for x in args.pause.split(":")) if args.pause else None
    received = Counter()
    commands = Counter()
    from_components = Counter()
    sent = 0

    def send_frame(msg):
        nonlocal sent
        if args.sign_key:
            tx.srcSystem, tx.srcComponent = msg.get_srcSystem(), msg.get_srcComponent()
            buf = msg.pack(tx)
        else:
            buf = msg.get_msgbuf()
        sock.sendto(bytes(buf), dest)
        sent += 1

    def poll():
        while True:
            try:
                data, _ = sock.recvfrom(65535)
            except BlockingIOError:
                return
            try:
                msgs = rx.parse_buffer(data) or []
            except mavlink.MAVError:
                received["UNPARSEABLE"] += 1
                continue
            for m in msgs:
                mtype = m.get_type()
                received[mtype] += 1
                from_components[f"{m.get_srcSystem()}/{m.get_srcComponent()}"] += 1
                if mtype == "COMMAND_LONG":
                    commands[int(m.command)] += 1
                    if m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
                        result = (mavlink.MAV_RESULT_DENIED if args.refuse_intervals
                                  else mavlink.MAV_RESULT_ACCEPTED)
                        tx.srcSystem, tx.srcComponent = 1, 1
                        ack = tx.command_ack_encode(m.command, result)
                        sock.sendto(bytes(ack.pack(tx)), dest)

    log = mavutil.mavlink_connection(args.log, dialect=dialect.NAME, robust_parsing=True)
    t0_log = None
    t0_wall = time.monotonic()
    try:
        while True:
            msg = log.recv_msg()
            if msg is None:
                break
            if msg.get_type() == "BAD_DATA":
                continue
            stamp = getattr(msg, "_timestamp", None)
            if stamp is None:
                continue
            if t0_log is None:
                t0_log = stamp + args.start
            rel = stamp - t0_log
            if rel < 0:
                continue
            if args.duration is not None and rel > args.duration:
                break
            if any(msg.get_type() == m and rel >= t for m, t in args.drop):
                continue
            if pause and pause[0] <= rel < pause[1]:
                continue
            due = t0_wall + rel / args.speed
            while True:
                poll()
                delay = due - time.monotonic()
                if delay <= 0:
                    break
                time.sleep(min(delay, 0.01))
            send_frame(msg)
        end = time.monotonic() + 0.3
        while time.monotonic() < end:  # last replies
            poll()
            time.sleep(0.01)
    finally:
        report = {"sent": sent, "received": dict(received), "commands": {str(k): v for k, v in commands.items()},
                  "from": dict(from_components)}
        if args.report:
            Path(args.report).write_text(json.dumps(report, indent=1))
        sock.close()
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
