"""``companion dashboard --web``: ``GET /api/fleet`` is the ``--once --json`` view,
the access token, the listen address; a real dashboard process fed by the service's
real ZenohFeed on loopback, asked over real HTTP."""

from __future__ import annotations

import json
import socket
import subprocess
import sys

import pytest

from companion.dashboard.web_options import WebOptions
from dashboard_web import WebDashboard
from test_dashboard import Publisher, wait_for
from test_hardening_zenoh_tls import free_tcp_port, pki, service_config  # noqa: F401 (fixture)
from test_service_helpers import env, free_port


def _without_ages(view: dict) -> dict:
    """The fleet view minus what differs between two observers a moment apart."""
    for v in view["vehicles"].values():
        v.pop("health_age_s")
        v["attitude"].pop("age_s")
        for e in v["events"]:
            e.pop("age_s")
    return view


@pytest.fixture
def feed():
    port = free_port(socket.SOCK_STREAM)
    pub = Publisher(port)
    pub.failed = ("gps",)
    pub.start()
    yield port
    pub.close()


def test_api_fleet_is_the_once_json_view(feed):
    with WebDashboard("--connect", f"tcp/127.0.0.1:{feed}") as web:
        assert wait_for(lambda: "42" in json.loads(web.get("/api/fleet")[1])["vehicles"])
        once = subprocess.run([sys.executable, "-m", "companion.cli", "dashboard", "--once", "--wait", "3",
                               "--json", "--connect", f"tcp/127.0.0.1:{feed}"],
                              capture_output=True, text=True, timeout=60, env=env())
        status, body, headers = web.get("/api/fleet")
        assert web.close() == 0  # SIGTERM: a clean stop
    assert once.returncode == 1  # gps failed
    assert status == 200 and headers["Content-Type"].startswith("application/json")
    api = json.loads(body)
    v = api["vehicles"]["42"]
    assert v["status"] == "live" and v["sensors"]["gps"]["state"] == "failed"
    assert v["attitude"]["current"] and v["attitude"]["sources"]["roll"] == "ahrs"
    # the same builder: identical apart from ages (and the attitude's time stamp)
    once_view = json.loads(once.stdout)
    for view in (api, once_view):
        view["vehicles"]["42"].pop("time_boot_s")
    assert _without_ages(api) == _without_ages(once_view)


def test_page_and_its_assets_ship_in_the_package(feed):
    with WebDashboard("--connect", f"tcp/127.0.0.1:{feed}") as web:
        status, page, _ = web.get("/")
        assert status == 200 and b"<title>companion fleet health</title>" in page
        for asset in ("static/dashboard.js", "static/dashboard.css"):
            assert asset.encode() in page
            status, body, _ = web.get(asset)
            assert status == 200 and len(body) > 1000
        # nothing the page loads comes from another host
        assert b"http://" not in page and b"https://" not in page


def test_access_token_guards_data_and_page_not_the_static_code(feed):
    with WebDashboard("--connect", f"tcp/127.0.0.1:{feed}", "--token", "s3cret") as web:
        for path, headers in (("/api/fleet", {}), ("/", {}), ("/ws", {}),
                              ("/api/fleet?token=wrong", {}),
                              ("/api/fleet", {"Authorization": "Bearer wrong"}),
                              ("/api/fleet", {"Authorization": "s3cret"})):
            status, body, _ = web.get(path, headers)
            assert status == 401, (path, headers, status)
            assert b"access token" in body
        assert web.get("/api/fleet", {"Authorization": "Bearer s3cret"})[0] == 200
        assert web.get("/api/fleet?token=s3cret")[0] == 200
        assert web.get("/?token=s3cret")[0] == 200
        assert web.get("/static/dashboard.js")[0] == 200  # code, no fleet data
    assert "access token required" in web.stderr and "NOT loopback" not in web.stderr


def test_token_from_the_environment_and_a_non_loopback_listen_are_announced(feed):
    with WebDashboard("--connect", f"tcp/127.0.0.1:{feed}", listen="0.0.0.0:0",
                      extra_env={"COMPANION_DASHBOARD_TOKEN": "from-env"}) as web:
        assert web.get("/api/fleet")[0] == 401
        assert web.get("/api/fleet?token=from-env")[0] == 200
    assert "NOT loopback" in web.stderr and "access token required" in web.stderr
    assert "no access token" not in web.stderr


def test_listen_options():
    assert WebOptions.from_args("127.0.0.1:8080", None).loopback
    assert WebOptions.from_args("[::1]:8080", None).loopback
    assert WebOptions.from_args("localhost:0", None).loopback
    open_lan = WebOptions.from_args("0.0.0.0:8080", None)
    assert not open_lan.loopback and open_lan.token is None
    assert any("no access token" in n for n in open_lan.startup_notes())
    assert not WebOptions.from_args("127.0.0.1:8080", None).startup_notes()
    for bad in ("8080", "host:", ":8080", "host:99999", "host:http"):
        with pytest.raises(ValueError, match="--listen must be HOST:PORT"):
            WebOptions.from_args(bad, None)


@pytest.mark.parametrize("args, message", [
    (["--listen", "nonsense"], "--listen must be HOST:PORT"),
    (["--web", "--once"], "exclude each other"),
    (["--token", " "], "--token must not be empty"),
    (["--zenoh-config", "/nonexistent/client.json5"], "cannot open the Zenoh session"),  # as the table
])
def test_bad_web_options_are_exit_2(args, message):
    cmd = [sys.executable, "-m", "companion.cli", "dashboard", "--web", *args]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=60, env=env())
    assert out.returncode == 2 and message in out.stderr, out.stderr


def test_address_in_use_is_exit_2():
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        out = subprocess.run([sys.executable, "-m", "companion.cli", "dashboard", "--web", "--listen",
                              f"127.0.0.1:{port}", "--connect", f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"],
                             capture_output=True, text=True, timeout=60, env=env())
    assert out.returncode == 2 and "cannot listen on" in out.stderr, out.stderr


def _client_json5(pki, port: int, stem: str):
    """A dashboard's --zenoh-config: client over TLS with ``stem``'s certificate."""
    path = pki / f"dashboard-{stem}-{port}.json5"
    path.write_text(json.dumps({
        "mode": "client", "connect": {"endpoints": [f"tls/127.0.0.1:{port}"], "timeout_ms": 3000},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"link": {"tls": {
            "root_ca_certificate": str(pki / "ca.pem"), "enable_mtls": True,
            "connect_certificate": str(pki / f"{stem}.pem"),
            "connect_private_key": str(pki / f"{stem}-key.pem")}}}}))
    return path


def test_web_subscription_uses_the_zenoh_tls_and_access_control_config(pki):  # noqa: F811
    """examples/zenoh-secure.json5 on the service: the listed ground station's
    certificate shows the vehicle on the page's API, an unlisted one sees nothing."""
    port = free_tcp_port()
    pub = Publisher(port, sysid=1, config_file=str(service_config(pki, port))).start()
    try:
        with WebDashboard("--zenoh-config", str(_client_json5(pki, port, "ground"))) as web:
            assert wait_for(lambda: "1" in json.loads(web.get("/api/fleet")[1])["vehicles"], 20), \
                "the listed ground station saw no vehicle"
        with WebDashboard("--zenoh-config", str(_client_json5(pki, port, "intruder"))) as web:
            assert not wait_for(lambda: json.loads(web.get("/api/fleet")[1])["vehicles"], 4), \
                "a certificate not in the access-control list saw the fleet"
    finally:
        pub.close()
