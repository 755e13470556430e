"""How many vehicles the web dashboard keeps at 10 Hz, and what the page costs.

    python benchmarks/bench_dashboard_web.py [--vehicles 1 10 20 40 80] [--seconds 12]

For each fleet size N, three real processes on loopback:

* a synthetic fleet: one Zenoh session (peer, listening on a free port) publishing,
  for each of N vehicles, a liveliness token, ``attitude`` and ``estimates`` at 10 Hz
  (the service's ``[zenoh] rate_hz``; estimates with 48 channels, about the size the
  service sends) and ``health`` at 1 Hz. The roll it publishes encodes its own send
  time (``roll_rad = time.time() % 1``), so the page can tell how old what it shows is;
* ``companion dashboard --web`` subscribed to it;
* the page in Debian's headless Chromium (Playwright).

Figures per N over ``--seconds`` once every card is on the page:
``page_attitude_hz`` (median and minimum over vehicles of the attitude points the page
received per second; 10 = all of them), ``shown_age_s`` p50/p95 (age of the attitude
drawn on each card when sampled every 0.25 s: publish interval + transport + push
period), ``published_hz`` (what the synthetic fleet achieved: if it falls short the
publisher, not the page, is the limit), the page's main-thread busy share from
Chromium's own ``Performance.getMetrics`` (TaskDuration; 1.0 = one core), the
dashboard server's CPU share, and bytes pushed per second. "Keeps 10 Hz" = the
slowest vehicle's ``page_attitude_hz`` >= 9.5 and p95 age < 0.5 s. Ratios are
against the first N of the same run. The page draws the canvases of on-screen cards
only (``cards_on_screen``; 1440x900 shows about four); ``--all-visible`` makes the
viewport tall enough for every card. The machine is shared: figures are noisy.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.testing.web_dashboard import WebDashboard, browser  # noqa: E402
from companion.testing.processes import env, free_port, wait_tcp  # noqa: E402

RATE_HZ = 10.0


def publish(n: int, port: int, seconds: float) -> None:
    """The synthetic fleet (run as a child process); prints its achieved rate as JSON."""
    import zenoh

    from companion.service.zenoh_feed import zenoh_config

    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))  # the bench is done measuring
    session = zenoh.open(zenoh_config(None, f"tcp/127.0.0.1:{port}"))
    sysids = range(1, n + 1)
    tokens = [session.liveliness().declare_token(f"companion/{i}/alive") for i in sysids]
    pubs = {(i, t): session.declare_publisher(f"companion/{i}/{t}")
            for i in sysids for t in ("attitude", "estimates", "health")}
    sensors = {s: {"state": "ok", "confidence": 1.0, "flags": [], "reason": "data received and valid"}
               for s in ("imu", "accel", "gyro", "mag", "gps", "airspeed", "baro", "ahrs")}
    link = {"connected": True, "age_s": 0.02, "target_system": 1, "autopilot": "ardupilot"}
    values = {f"channel_{k}": 0.001 * k for k in range(46)}
    sent, tick, t0 = 0, 0, time.monotonic()
    while time.monotonic() - t0 < seconds and not stop:
        for i in sysids:
            now = time.time()
            att = {"schema": 1, "sysid": i, "time_boot_s": now, "roll_rad": now % 1.0,
                   "pitch_rad": 0.05 * math.sin(now), "heading_rad": (0.1 * now) % (2 * math.pi),
                   "rates_rad_s": [0.0, 0.0, 0.0],
                   "sources": {"roll_source": "ahrs", "pitch_source": "ahrs", "heading_source": "ahrs"}}
            pubs[i, "attitude"].put(json.dumps(att))
            est = {"schema": 1, "sysid": i, "time_boot_s": now,
                   "values": dict(values, ekf_roll=now % 1.0 + 0.01, ekf_pitch=0.0),
                   "labels": {"roll_source": "ahrs"}}
            pubs[i, "estimates"].put(json.dumps(est))
            if tick % int(RATE_HZ) == 0:
                pubs[i, "health"].put(json.dumps({"schema": 1, "sysid": i, "time_boot_s": now,
                                                  "bitmask": 0, "link": link, "sensors": sensors}))
            sent += 1
        tick += 1
        time.sleep(max(0.0, t0 + tick / RATE_HZ - time.monotonic()))
    print(json.dumps({"published_hz": sent / n / (time.monotonic() - t0)}), flush=True)
    for tok in tokens:
        tok.undeclare()
    session.close()


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def percentile(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))] if xs else None


AGES_JS = """() => {
  const now = Date.now() / 1000, ages = [];
  for (const v of Object.values(window.__dash.lastFleet.vehicles)) {
    const r = v.roll_deg; if (r == null) continue;
    ages.push(((now - r * Math.PI / 180) % 1 + 1) % 1);
  }
  return ages;
}"""


def measure(n: int, seconds: float, pw, all_visible: bool) -> dict:
    zport = free_port(__import__("socket").SOCK_STREAM)
    warmup = 120.0  # the publisher is stopped once measured; this is only its upper bound
    fleet = subprocess.Popen([sys.executable, __file__, "--publish", str(n), "--port", str(zport),
                              "--seconds", str(seconds + warmup)], cwd=ROOT, env=env(),
                             stdout=subprocess.PIPE, text=True)
    try:
        wait_tcp(zport, 20)
        with WebDashboard("--connect", f"tcp/127.0.0.1:{zport}") as web:
            chromium = browser(pw)
            try:
                # 1440 px wide = two cards a row, each about 330 px tall
                height = min(16000, 100 + 345 * math.ceil(n / 2)) if all_visible else 900
                page = chromium.new_page(viewport={"width": 1440, "height": height})
                cdp = page.context.new_cdp_session(page)
                cdp.send("Performance.enable")
                page.goto(web.url)
                page.wait_for_function(f"() => document.querySelectorAll('.vehicle').length >= {n}",
                                       timeout=60_000)
                page.wait_for_timeout(2000)

                def task_s():
                    return {m["name"]: m["value"] for m in cdp.send("Performance.getMetrics")["metrics"]}

                start = page.evaluate("() => JSON.stringify(window.__dash)")
                m0, c0, w0 = task_s(), cpu_seconds(web.proc.pid), time.monotonic()
                ages = []
                while time.monotonic() - w0 < seconds:
                    ages += page.evaluate(AGES_JS)
                    page.wait_for_timeout(250)
                end = page.evaluate("() => JSON.stringify(window.__dash)")
                m1, c1, wall = task_s(), cpu_seconds(web.proc.pid), time.monotonic() - w0
                visible = page.evaluate("() => [...document.querySelectorAll('.vehicle')].filter("
                                        "(c) => c.getBoundingClientRect().top < innerHeight).length")
            finally:
                chromium.close()
    finally:
        fleet.terminate()
        out, _ = fleet.communicate(timeout=60)
    a, b = json.loads(start), json.loads(end)
    rates = [(b["points"][s].get("ahrs", 0) - a["points"].get(s, {}).get("ahrs", 0)) / wall
             for s in b["points"]]
    return {"vehicles": n, "cards": len(b["points"]), "cards_on_screen": visible,
            "page_attitude_hz_median": round(statistics.median(rates), 2),
            "page_attitude_hz_min": round(min(rates), 2),
            "shown_age_s_p50": round(percentile(ages, 0.5), 3), "shown_age_s_p95": round(percentile(ages, 0.95), 3),
            "published_hz": round(json.loads(out.strip().splitlines()[-1])["published_hz"], 2),
            "pushes_per_s": round((b["messages"] - a["messages"]) / wall, 2),
            "pushed_kB_per_s": round((b["bytes"] - a["bytes"]) / wall / 1000, 1),
            "page_main_thread_share": round((m1["TaskDuration"] - m0["TaskDuration"]) / wall, 3),
            "page_script_share": round((m1["ScriptDuration"] - m0["ScriptDuration"]) / wall, 3),
            "page_layout_style_share": round((m1["LayoutDuration"] + m1["RecalcStyleDuration"]
                                              - m0["LayoutDuration"] - m0["RecalcStyleDuration"]) / wall, 3),
            "server_cpu_share": round((c1 - c0) / wall, 3)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, nargs="+", default=[1, 10, 20, 40, 80])
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--all-visible", action="store_true",
                    help="a viewport tall enough for every card (all canvases drawn)")
    ap.add_argument("--publish", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--port", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.publish:
        return publish(args.publish, args.port, args.seconds)
    from playwright.sync_api import sync_playwright

    rows = []
    with sync_playwright() as pw:
        for n in args.vehicles:
            row = measure(n, args.seconds, pw, args.all_visible)
            row["keeps_10_hz"] = row["page_attitude_hz_min"] >= 9.5 and row["shown_age_s_p95"] < 0.5
            rows.append(row)
            print(json.dumps(row), flush=True)
    base = rows[0]
    kept = [r["vehicles"] for r in rows if r["keeps_10_hz"]]
    print(json.dumps({
        "keeps_10_hz_up_to_vehicles": max(kept) if kept else 0,
        "vs_first": {r["vehicles"]: {
            "page_main_thread_x": round(r["page_main_thread_share"] / max(base["page_main_thread_share"], 1e-6), 1),
            "server_cpu_x": round(r["server_cpu_share"] / max(base["server_cpu_share"], 1e-6), 1)}
            for r in rows},
        "load_average": os.getloadavg(), "note": "shared 2-core machine: noisy"}, indent=1))


if __name__ == "__main__":
    main()
