"""The web dashboard's real page in headless Chromium (Debian's, driven by Playwright),
fed by real Zenoh: a real-time replay of the real 10 Hz ALFA log with an injected
AHRS loss, and the service's own ZenohFeed for the staleness and token paths."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys

import pytest
from playwright.sync_api import sync_playwright

from dashboard_web import WebDashboard, browser, require_chromium
from real_data import ALFA_TLOG, require
from test_dashboard import Publisher
from test_service_helpers import REPO, env, free_port, free_ports, write_config
from companion.testing.tlog import tlog_excerpt as _excerpt

CARD = ".vehicle"


def _watch_console(page) -> list:
    errors = []
    page.on("pageerror", lambda exc: errors.append(f"uncaught: {exc}"))
    page.on("console", lambda m: errors.append(m.text) if m.type in ("error", "warning") else None)
    return errors


def _order(page) -> list:
    return page.eval_on_selector_all(CARD, "cards => cards.map((c) => c.dataset.sysid)")


def _card(page, sysid=None) -> dict:
    """What an operator sees on a vehicle's card (default: the real replay's, not 42)."""
    return page.evaluate("""(sysid) => {
      const c = sysid ? document.querySelector(`.vehicle[data-sysid='${sysid}']`)
                      : document.querySelector('.vehicle:not([data-sysid="42"])');
      const q = (s) => c.querySelector(s);
      const src = {};
      c.querySelectorAll('.src').forEach((s) => { src[s.className.match(/src-(\\w+)/)[1]] = s.dataset.source; });
      return {status: c.dataset.status, current: q('.att').dataset.current, roll: q('.roll').textContent,
              pitch: q('.pitch').textContent, heading: q('.heading').textContent, sources: src,
              note: q('.att-note').textContent, link: q('.link').dataset.link,
              ahrs: q('.tile[data-sensor=ahrs]').dataset.state, ahrs_title: q('.tile[data-sensor=ahrs]').title,
              events: q('.events').textContent, sysid: c.dataset.sysid};
    }""", sysid)


def _number(text: str) -> float:
    return float(text)  # raises on the blank "–"


def test_page_follows_a_real_replay_through_an_ahrs_loss_to_offline(tmp_path):
    require_chromium()
    log = _excerpt(require(ALFA_TLOG), tmp_path / "excerpt.tlog", 20.0, 36.0)
    mav_port, zenoh_port = free_ports()
    config = write_config(tmp_path, zenoh_port)
    replay_cmd = [sys.executable, "-m", "companion.cli", "replay", str(log),
                  "--realtime", "--speed", "2", "--config", str(config), "--inject", "ahrs:loss@16",
                  "--mavlink-out", f"udpout:127.0.0.1:{mav_port}"]
    replay = None
    other_port = free_port(socket.SOCK_STREAM)
    other = Publisher(other_port, sysid=42)  # a second vehicle, its GPS suspect all along
    other.suspect = ("gps",)
    other.start()
    with WebDashboard("--connect", f"tcp/127.0.0.1:{zenoh_port}", "--connect", f"tcp/127.0.0.1:{other_port}") \
            as web, sync_playwright() as pw:
        chromium = browser(pw)
        try:
            page = chromium.new_page(viewport={"width": 1460, "height": 420})
            errors = _watch_console(page)
            page.goto(web.url)
            page.wait_for_selector(f"{CARD}[data-sysid='42'][data-status=live]", timeout=20_000)
            replay = subprocess.Popen(replay_cmd, cwd=REPO, env=env(), stdout=subprocess.DEVNULL,
                                      stderr=open(tmp_path / "replay.stderr", "w"))
            # 1. the vehicle appears, live, attitude from the autopilot's AHRS
            real = f"{CARD}:not([data-sysid='42'])"
            page.wait_for_selector(f"{real}[data-status=live] .tile[data-sensor=ahrs][data-state=ok]",
                                   timeout=40_000)
            page.wait_for_selector(f"{real} .att[data-current=true]", timeout=10_000)
            # the selector returns to the AHRS 1 s after its health turns ok (switch-up hold)
            page.wait_for_function("() => [...document.querySelectorAll("
                                   "'.vehicle:not([data-sysid=\"42\"]) .src')]"
                                   ".every((s) => s.dataset.source === 'ahrs')", timeout=10_000)
            before = _card(page)
            assert _order(page) == ["42", before["sysid"]]  # worst first: 42's suspect GPS
            assert before["sources"] == {"roll": "ahrs", "pitch": "ahrs", "heading": "ahrs"}, before
            assert -90 < _number(before["roll"]) < 90 and 0 <= _number(before["heading"]) <= 360
            assert before["link"] == "up" and before["ahrs_title"].startswith("ahrs: ok")
            # 2. the injected loss: AHRS tile failed with its reason, the source changes
            page.wait_for_selector(f"{real} .tile[data-sensor=ahrs][data-state=failed]", timeout=30_000)
            page.wait_for_function("() => { const s = document.querySelector("
                                   "'.vehicle:not([data-sysid=\"42\"]) .src-roll');"
                                   " return s && s.dataset.source !== 'ahrs'; }", timeout=10_000)
            during = _card(page)
            assert _order(page) == [during["sysid"], "42"]  # a failed AHRS is worse
            assert during["status"] == "live" and during["current"] == "true", during
            assert "no ahrs data for" in during["ahrs_title"], during["ahrs_title"]
            assert during["sources"]["roll"] != "ahrs" and during["sources"]["pitch"] != "ahrs"
            assert -90 < _number(during["roll"]) < 90  # the virtual attitude stands in
            assert "ahrs → failed: no ahrs data for" in during["events"]
            shot = tmp_path / "dashboard_ahrs_loss.png"
            page.wait_for_timeout(3000)  # a few seconds of the virtual attitude in the trace
            page.screenshot(path=str(shot))
            assert shot.stat().st_size > 20_000
            if os.environ.get("DASHBOARD_SCREENSHOT"):  # how docs/img/dashboard_ahrs_loss.png is made
                shutil.copy(shot, os.environ["DASHBOARD_SCREENSHOT"])
            counts = page.evaluate(f"() => window.__dash.traceCounts('{during['sysid']}')")
            assert counts["ahrs"] > 20 and counts["virtual"] > 10 and counts["ekf"] > 20, counts
            api = web.get("/api/fleet")
            assert api[0] == 200
            v = json.loads(api[1])["vehicles"][during["sysid"]]
            assert v["sensors"]["ahrs"]["state"] == "failed" and v["attitude"]["sources"]["roll"] != "ahrs"
            # 3. the replay ends, its liveliness token goes: offline, no attitude shown
            page.wait_for_selector(f"{real}[data-status=offline]", timeout=60_000)
            after = _card(page)
            assert after["current"] == "false" and after["roll"] == after["pitch"] == after["heading"] == "–"
            assert after["sources"] == {} and "vehicle offline" in after["note"], after
            assert page.text_content(f"{real} .status") == "OFFLINE" and _order(page)[0] == after["sysid"]
            assert _card(page, "42")["status"] == "live"  # the other vehicle is unaffected
            assert replay.wait(30) == 0, (tmp_path / "replay.stderr").read_text()[-2000:]
            assert errors == [], errors
        finally:
            chromium.close()
            other.close()
            if replay is not None and replay.poll() is None:
                replay.kill()


def test_page_marks_everything_stale_when_its_push_stream_stops_and_uses_its_token():
    """A quiet push stream (dashboard server frozen) must not leave numbers looking live."""
    require_chromium()
    port = free_port(socket.SOCK_STREAM)
    pub = Publisher(port, sysid=42).start()
    try:
        with WebDashboard("--connect", f"tcp/127.0.0.1:{port}", "--token", "tok") as web, \
                sync_playwright() as pw:
            chromium = browser(pw)
            try:
                page = chromium.new_page()
                errors = _watch_console(page)
                page.goto(web.url + "?token=tok")  # the page passes it on to /ws
                page.wait_for_selector(f"{CARD}[data-sysid='42'][data-status=live] .att[data-current=true]",
                                       timeout=20_000)
                assert _number(_card(page, "42")["roll"]) == pytest.approx(11.5, abs=0.05)
                web.proc.send_signal(signal.SIGSTOP)  # the stream goes quiet, the socket stays open
                try:
                    page.wait_for_selector(f"{CARD}[data-status=stale] .att[data-current=false]", timeout=10_000)
                    frozen = _card(page, "42")
                    assert frozen["roll"] == "–" and "STALE" in page.text_content(f"{CARD} .status")
                    assert page.get_attribute("#conn", "data-state") == "down"
                finally:
                    web.proc.send_signal(signal.SIGCONT)
                page.wait_for_selector(f"{CARD}[data-status=live] .att[data-current=true]", timeout=15_000)
                pub.close()  # the service goes away: its token with it
                page.wait_for_selector(f"{CARD}[data-status=offline]", timeout=20_000)
                assert _card(page, "42")["roll"] == "–"
                assert errors == [], errors
            finally:
                chromium.close()
    finally:
        if not pub._stop.is_set():
            pub.close()
