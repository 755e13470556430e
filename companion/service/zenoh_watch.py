"""Watch the service's Zenoh feed from another process (integration checks, debugging).

    python3 -m companion.service.zenoh_watch --connect tcp/127.0.0.1:7447
        [--prefix companion] [--timeout 30] [--until-gone] [--out result.json] [--print]

Subscribes to ``<prefix>/*/{attitude,estimates,health,events}``, watches the
liveliness tokens ``<prefix>/*/alive``, queries ``<prefix>/<sysid>/status`` once
the first attitude arrives, and writes what it saw as JSON. With ``--until-gone``
it exits as soon as a token that appeared disappears (the service stopped).
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from collections import Counter


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", required=True, help="Zenoh endpoint of the service")
    ap.add_argument("--prefix", default="companion")
    ap.add_argument("--timeout", type=float, default=30.0)
    ap.add_argument("--until-gone", action="store_true")
    ap.add_argument("--out", default=None)
    ap.add_argument("--print", action="store_true", help="print every sample")
    args = ap.parse_args(argv)

    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    lock = threading.Lock()
    counts = Counter()
    first = {}
    last = {}
    alive = []
    gone = threading.Event()
    status = {}

    def on_sample(sample):
        key = str(sample.key_expr)
        topic = key.rsplit("/", 1)[-1]
        try:
            payload = json.loads(sample.payload.to_string())
        except ValueError:
            payload = {"unparseable": True}
        with lock:
            counts[topic] += 1
            first.setdefault(topic, payload)
            last[topic] = payload
        if args.print:
            print(key, json.dumps(payload)[:200], flush=True)

    def on_alive(sample):
        kind = "put" if sample.kind == zenoh.SampleKind.PUT else "delete"
        with lock:
            alive.append({"key": str(sample.key_expr), "kind": kind, "t": time.monotonic()})
        if kind == "delete":
            gone.set()

    subs = [session.declare_subscriber(f"{args.prefix}/*/{t}", on_sample)
            for t in ("attitude", "estimates", "health", "events")]
    live = session.liveliness().declare_subscriber(f"{args.prefix}/*/alive", on_alive, history=True)
    deadline = time.monotonic() + args.timeout
    while time.monotonic() < deadline:
        if args.until_gone and gone.is_set():
            break
        with lock:
            att = first.get("attitude")
        if att is not None and not status:
            sysid = att.get("sysid")
            for reply in session.get(f"{args.prefix}/{sysid}/status", timeout=3.0):
                if reply.ok is not None:
                    status.update(json.loads(reply.ok.payload.to_string()))
                    break
        time.sleep(0.05)
    result = {"counts": dict(counts), "first": first, "last": last, "alive": alive,
              "status": status, "gone": gone.is_set()}
    for s in subs:
        s.undeclare()
    live.undeclare()
    session.close()
    text = json.dumps(result, indent=1, default=str)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(text)
    elif not args.print:
        print(text)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
