"""Command-line contracts and small behaviours of the service (issue 16): refused
options, own frames looped back, the ATTITUDE policy, Zenoh status key and encoding,
the missing-extra message."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from real_data import ALFA_TLOG, require
from test_service_helpers import REPO, env, free_port
from test_service_units import _engine, _msg


def _main(*argv) -> int:
    from companion.cli import main

    return main(list(argv))


def test_replay_refuses_options_it_would_ignore(tmp_path, capsys):
    log = str(require(ALFA_TLOG))
    assert _main("replay", log, "--realtime", "--out", str(tmp_path / "o")) == 2
    assert "--out would be ignored with --realtime" in capsys.readouterr().err
    assert _main("replay", log, "--out", str(tmp_path / "o"), "--speed", "2") == 2
    assert "--speed would be ignored without --realtime" in capsys.readouterr().err
    assert _main("replay", log, "--out", str(tmp_path / "o"), "--mavlink-out", "udpout:x:1") == 2
    assert _main("replay", log) == 2
    assert "--out DIR is required" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("argv, needle", [
    (["--source", "mavsdk", "--mavlink", "udpin:127.0.0.1:14550"], "takes a MAVSDK URL"),
    (["--mavlink", "udpin://127.0.0.1:14550"], "is a MAVSDK URL"),
    (["--mavlink", "udpin:127.0.0.1:14550", "--mavlink-out", "udp://127.0.0.1:1"], "pymavlink syntax"),
])
def test_run_refuses_a_url_of_the_wrong_family(argv, needle, capsys):
    assert _main("run", *argv) == 2
    assert needle in capsys.readouterr().err


def test_help_description_is_a_whole_sentence():
    from companion.cli import build_parser

    text = build_parser().format_help()
    assert "exposing" not in text and "same core." in text


def test_a_missing_extra_is_named_not_a_traceback(tmp_path):
    # jsbsim made unimportable in a fresh interpreter: what a service-only install sees
    code = ("import sys; sys.modules['jsbsim'] = None\n"
            "from companion.cli import main\n"
            f"sys.exit(main(['simulate', '--out', {str(tmp_path / 'f')!r}]))")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env(), capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 2, out.stderr[-2000:]
    assert "pip install 'companion-ar[sim]'" in out.stderr and "Traceback" not in out.stderr


def test_serial_link_without_pyserial_says_so(monkeypatch):
    from mavlink_bridge.link import MavLink

    monkeypatch.setitem(sys.modules, "serial", None)
    with pytest.raises(ValueError, match="pyserial"):
        MavLink("/dev/ttyS9,57600")


def test_own_frames_looped_back_never_count_as_the_autopilots():
    from mavlink_bridge import dialect

    m = dialect.mavlink
    mav = m.MAVLink(None)
    engine, _link = _engine()
    hb = _msg(mav, mav.heartbeat_encode(m.MAV_TYPE_FIXED_WING, m.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4),
              (1, 1))
    engine.on_message(hb, 0.0)
    ours = _msg(mav, mav.attitude_encode(1000, 0.5, 0.1, 1.0, 0, 0, 0), (1, 191))
    before = engine.chain.samples_in
    engine.on_message(ours, 0.1)
    assert engine.counters["own_frames_ignored"] == 1
    assert engine.chain.samples_in == before  # nothing reached the pipeline
    theirs = _msg(mav, mav.attitude_encode(1000, 0.5, 0.1, 1.0, 0, 0, 0), (1, 1))
    engine.on_message(theirs, 0.2)
    assert engine.chain.samples_in == before + 1


@pytest.mark.parametrize("mode, sources, sends", [
    ("fallback", ("ahrs", "ahrs"), False),
    ("fallback", ("ekf", "ekf"), True),
    ("fallback", ("roll_track_rate", "ahrs"), False),  # still the autopilot's pitch
    ("always", ("ahrs", "ahrs"), True),
    ("never", ("ekf", "ekf"), False),
])
def test_attitude_output_policy(mode, sources, sends):
    engine, _ = _engine(attitude_output=mode)
    snap = SimpleNamespace(labels={"roll_source": sources[0], "pitch_source": sources[1]})
    assert engine._sends_attitude(snap) is sends


def test_attitude_output_is_validated():
    from companion.service.config import ServiceConfig

    with pytest.raises(ValueError, match="attitude_output"):
        ServiceConfig(attitude_output="sometimes")


def test_zenoh_status_reply_on_the_concrete_key_and_json_encoding():
    import zenoh

    from companion.service.zenoh_feed import ZenohFeed, zenoh_config

    port = free_port(socket.SOCK_STREAM)
    feed = ZenohFeed(zenoh_config(None, f"tcp/127.0.0.1:{port}"), "companion",
                     lambda: {"schema": 1, "sysid": 7})
    client = None
    try:
        feed.bind(7)
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
        client = zenoh.open(conf)
        got = []
        sub = client.declare_subscriber("companion/**", lambda s: got.append(s))
        replies = []
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not (replies and got):
            feed.put("health", {"schema": 1})
            if not replies:
                replies = [r.ok for r in client.get("companion/*/status", timeout=5.0) if r.ok]
            time.sleep(0.2)
        assert replies and got, "no reply / sample over Zenoh within 30 s"
        assert str(replies[0].key_expr) == "companion/7/status"
        assert str(replies[0].encoding) == "application/json"
        assert json.loads(replies[0].payload.to_string())["sysid"] == 7
        assert str(got[0].key_expr) == "companion/7/health"
        assert str(got[0].encoding) == "application/json"
        sub.undeclare()
    finally:
        if client is not None:
            client.close()
        feed.close()


def test_unit_documentation_is_a_file_the_install_puts_there():
    import re

    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib

    unit = (REPO / "systemd" / "companion.service").read_text()
    doc = re.search(r"^Documentation=file://(\S+)$", unit, re.M).group(1)
    venv, _, rel = doc.partition("/venv/")
    assert venv == "/opt/companion" and "/opt/companion/venv/bin/companion" in unit
    data = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["data-files"]
    folder, name = rel.rsplit("/", 1)
    assert any(Path(f).name == name and (REPO / f).exists() for f in data[folder]), data
