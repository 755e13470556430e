"""``companion dashboard --web``: the fleet as one live page (aiohttp).

Routes: ``/`` the page, ``/static/*`` its JS and CSS (package data, no build step,
nothing fetched from elsewhere), ``GET /api/fleet`` the same JSON as ``--once
--json`` (:func:`~.model.fleet_summary`), ``/ws`` a WebSocket on which the server
*pushes* the fleet: a full message (summary + the kept minute of trace) on connect,
then, every ``PUSH_PERIOD_S`` when something arrived (and at least every
``KEEPALIVE_S`` so staleness is re-evaluated), the summary and the trace points
received since the previous push. The browser never polls.

With a token, every route but ``/static/`` (package code, no fleet data) answers
401 unless the request carries ``Authorization: Bearer TOKEN`` or ``?token=TOKEN``
(browsers cannot set headers on a WebSocket, so the page passes its own query on).
"""

from __future__ import annotations

import asyncio
import hmac
import json
import logging
import signal
import sys
from pathlib import Path
from typing import Dict, Optional, Set

from aiohttp import WSMsgType, web

from .model import fleet_summary, trace_points
from .web_options import WebOptions

log = logging.getLogger(__name__)

STATIC = Path(__file__).with_name("static")
PUSH_PERIOD_S = 0.1  # at most 10 pushes a second: the feed's own 10 Hz
KEEPALIVE_S = 0.5  # a push at least this often, so "stale" appears on time
SEND_TIMEOUT_S = 2.0  # a client that cannot take a push for this long is dropped


class FleetPusher:
    """Builds one message per push for every connected page and sends it."""

    def __init__(self, sub, stale_after_s: float):
        self.sub = sub
        self.stale_after_s = stale_after_s
        self.clients: Set[web.WebSocketResponse] = set()
        self.pushes = 0
        self._sent: Dict[int, int] = {}  # sysid -> last trace seq pushed
        self._version = -1

    def message(self, full: bool) -> str:
        """The summary plus trace points: all kept ones (``full``) or those since the
        last push. Called under nothing; takes the subscriber's lock itself."""
        with self.sub.lock:
            now = self.sub.clock()
            data = {"type": "full" if full else "update", "now_s": round(now, 3),
                    "stale_s": self.stale_after_s,
                    "fleet": fleet_summary(self.sub.state, now, self.stale_after_s),
                    "trace": trace_points(self.sub.state, None if full else self._sent)}
            if not full:
                self._mark_sent()
        return json.dumps(data, separators=(",", ":"))

    def _mark_sent(self) -> None:
        """Everything up to now counts as pushed (caller holds the lock)."""
        self._sent = {sysid: v.trace_seq for sysid, v in self.sub.state.vehicles.items()}
        self._version = self.sub.state.version

    async def run(self, stop: asyncio.Event) -> None:
        """Push until ``stop``: when the state changed, or every ``KEEPALIVE_S``."""
        loop = asyncio.get_running_loop()
        last = loop.time()
        while not stop.is_set():
            try:
                await asyncio.wait_for(stop.wait(), PUSH_PERIOD_S)
            except asyncio.TimeoutError:
                pass
            if stop.is_set():
                break
            changed = self.sub.state.version != self._version
            if not self.clients or not (changed or loop.time() - last >= KEEPALIVE_S):
                if not self.clients:
                    with self.sub.lock:
                        self._mark_sent()  # nobody missed anything
                continue
            last = loop.time()
            text = self.message(full=False)
            self.pushes += 1
            await asyncio.gather(*(self._send(ws, text) for ws in list(self.clients)))

    async def _send(self, ws: web.WebSocketResponse, text: str) -> None:
        try:
            await asyncio.wait_for(ws.send_str(text), SEND_TIMEOUT_S)
        except (ConnectionError, asyncio.TimeoutError, RuntimeError) as exc:
            log.info("dashboard: dropping a page that cannot keep up (%s)", exc.__class__.__name__)
            self.clients.discard(ws)
            await ws.close()


def _authorised(request: web.Request, token: Optional[str]) -> bool:
    if token is None:
        return True
    header = request.headers.get("Authorization", "")
    given = header[len("Bearer "):] if header.startswith("Bearer ") else request.query.get("token", "")
    return hmac.compare_digest(given.encode(), token.encode())


def build_app(sub, options: WebOptions, stale_after_s: float) -> web.Application:
    """The aiohttp application (routes above); ``app["pusher"]`` is the pusher."""
    pusher = FleetPusher(sub, stale_after_s)

    @web.middleware
    async def auth(request: web.Request, handler):
        if not request.path.startswith("/static/") and not _authorised(request, options.token):
            return web.Response(status=401, text="401: missing or wrong access token "
                                "(Authorization: Bearer TOKEN, or ?token=TOKEN)\n")
        return await handler(request)

    async def index(_request):
        return web.FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})

    async def api_fleet(_request):
        with sub.lock:
            body = fleet_summary(sub.state, sub.clock(), stale_after_s)
        return web.json_response(body)

    async def websocket(request):
        ws = web.WebSocketResponse(heartbeat=10.0)
        await ws.prepare(request)
        await ws.send_str(pusher.message(full=True))
        pusher.clients.add(ws)
        try:
            async for msg in ws:  # the page sends nothing; this waits for its close
                if msg.type == WSMsgType.ERROR:
                    break
        finally:
            pusher.clients.discard(ws)
        return ws

    app = web.Application(middlewares=[auth])
    app["pusher"] = pusher
    app.router.add_get("/", index)
    app.router.add_get("/api/fleet", api_fleet)
    app.router.add_get("/ws", websocket)
    app.router.add_static("/static/", STATIC)
    return app


async def _serve(sub, options: WebOptions, stale_after_s: float) -> int:
    app = build_app(sub, options, stale_after_s)
    runner = web.AppRunner(app, handle_signals=False, access_log=None)
    await runner.setup()
    site = web.TCPSite(runner, options.host, options.port)
    try:
        await site.start()
    except OSError as exc:
        await runner.cleanup()
        print(f"companion dashboard: cannot listen on {options.host}:{options.port}: {exc}",
              file=sys.stderr)
        return 2
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    for note in options.startup_notes():
        print(f"companion dashboard: {note}", file=sys.stderr)
    host = f"[{options.host}]" if ":" in options.host else options.host
    port = runner.addresses[0][1]  # the real one when --listen HOST:0
    print(f"companion dashboard: serving http://{host}:{port}/ (Ctrl-C to stop)", flush=True)
    pushing = asyncio.ensure_future(app["pusher"].run(stop))
    try:
        await stop.wait()
    finally:
        await pushing
        for ws in list(app["pusher"].clients):
            await ws.close()
        await runner.cleanup()
    return 0


def serve(sub, options: WebOptions, stale_after_s: float) -> int:
    """Serve until SIGINT/SIGTERM; exit code 0, or 2 when the address is unusable."""
    return asyncio.run(_serve(sub, options, stale_after_s))
