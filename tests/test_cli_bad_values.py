"""Bad values on the command line and in the Zenoh settings (a new user's mistakes):
a setting that can never work exits 2 naming it; trouble that may pass (a Zenoh port
in use, a serial device not there yet) is logged and lived with; Ctrl-C during a
replay keeps its output. Real processes, sockets and logs throughout."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time

import pytest

from real_data import ALFA_TLOG, require
from test_service_helpers import (REPO, Client, env, free_port, free_ports, start_fake_autopilot,
                                  start_service, stop, write_config)


def _companion(*argv, timeout=90):
    return subprocess.run([sys.executable, "-m", "companion.cli", *argv], cwd=REPO, env=env(),
                          capture_output=True, text=True, timeout=timeout)


# ------------------------------------------------------------- Zenoh at start-up
def test_a_zenoh_port_in_use_loses_zenoh_but_not_the_mavlink_output(tmp_path):
    log = require(ALFA_TLOG)
    busy = socket.socket(socket.AF_INET, socket.SOCK_STREAM)  # another process's listener
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    mav_port = free_port()
    config = write_config(tmp_path, busy.getsockname()[1])
    service = start_service(tmp_path, mav_port, config)
    client = Client(mav_port)
    autopilot = None
    try:
        deadline = time.monotonic() + 30
        while "listening on" not in (tmp_path / "service.stderr").read_text():
            assert service.poll() is None, (tmp_path / "service.stderr").read_text()[-2000:]
            assert time.monotonic() < deadline, "service did not start"
            time.sleep(0.2)
        client.collect(0.5)
        autopilot = start_fake_autopilot(log, mav_port, tmp_path / "ap.json", "--start", "20",
                                         "--duration", "8", "--speed", "2")
        msgs = client.collect(25.0, until=lambda ms: sum(
            m.get_type() == "ATTITUDE" and m.get_srcComponent() == 191 for m in ms) >= 5)
    finally:
        code = stop(service)
        client.close()
        busy.close()
        if autopilot is not None and autopilot.poll() is None:
            autopilot.kill()
    stderr = (tmp_path / "service.stderr").read_text()
    assert code == 0, stderr[-3000:]
    assert "cannot open session" in stderr and "continuing without Zenoh" in stderr
    assert "Traceback" not in stderr
    assert "'zenoh_errors': 1" in stderr  # counted (the stop line prints the counters)
    ours = [m for m in msgs if m.get_srcComponent() == 191]
    assert sum(m.get_type() == "ATTITUDE" for m in ours) >= 5, "no MAVLink output without Zenoh"


@pytest.mark.parametrize("toml, extra, needle", [
    ('[zenoh]\nlisten = "tcp/127.0.0.1:notaport"\n', [], "[zenoh]: listen:"),
    ('[zenoh]\nlisten = "tcp/127.0.0.1:99999"\n', [], "[zenoh]: listen:"),
    ('[zenoh]\nconfig_file = "/nonexistent/zenoh.json5"\n', [], "[zenoh] config_file"),
    ("", ["--zenoh-config", "BAD"], "--zenoh-config"),
    # (these three only warned and ran without Zenoh)
    ('[zenoh]\nlisten = "tpc/127.0.0.1:27702"\n', [], "unknown Zenoh protocol 'tpc'"),
    ("", ["--zenoh-config", "BADEP"], "listen/endpoints: 'tcp/127.0.0.1:notaport'"),
    ('[zenoh]\nlisten = "vsock/VMADDR_CID_ANY:27730"\n', [], "zenoh: cannot open session"),
])
def test_a_zenoh_setting_that_can_never_work_exits_2_naming_it(tmp_path, toml, extra, needle):
    config = tmp_path / "c.toml"
    config.write_text(toml)
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: 'peer', nonsense")
    badep = tmp_path / "badep.json5"
    badep.write_text('{ mode: "peer", listen: { endpoints: ["tcp/127.0.0.1:notaport"] } }')
    extra = [str(bad) if a == "BAD" else str(badep) if a == "BADEP" else a for a in extra]
    out = _companion("run", "--mavlink", f"udpin:127.0.0.1:{free_port()}", "--config", str(config),
                     *extra)
    assert out.returncode == 2, out.stderr[-2000:]
    assert needle in out.stderr and "Traceback" not in out.stderr, out.stderr[-2000:]


def test_a_missing_zenoh_config_exits_2_before_a_missing_device_is_retried(tmp_path):
    # (the Zenoh config was read only once the MAVLink link opened: never, here)
    out = _companion("run", "--mavlink", f"/dev/companion-test-missing-{free_port()},57600",
                     "--zenoh-config", "/nonexistent.json5", timeout=30)
    assert out.returncode == 2, out.stderr[-2000:]
    assert "--zenoh-config '/nonexistent.json5'" in out.stderr and "retrying" not in out.stderr


def test_replay_realtime_with_an_output_that_does_not_open_exits_1_naming_it():
    log = require(ALFA_TLOG)
    url = f"tcp:127.0.0.1:{free_port()}"  # nobody listens: refused (an OSError traceback before)
    out = _companion("replay", str(log), "--realtime", "--mavlink-out", url, timeout=60)
    assert out.returncode == 1, out.stderr[-2000:]
    assert f"companion replay: cannot open --mavlink-out {url}" in out.stderr, out.stderr[-2000:]
    assert "Traceback" not in out.stderr


def test_replay_realtime_with_a_missing_zenoh_config_exits_2_naming_it():
    log = require(ALFA_TLOG)
    out = _companion("replay", str(log), "--realtime", "--zenoh-config", "/nonexistent.json5",
                     "--mavlink-out", f"udpout:127.0.0.1:{free_port()}")
    assert out.returncode == 2, out.stderr[-2000:]
    assert "--zenoh-config '/nonexistent.json5'" in out.stderr and "Traceback" not in out.stderr


# ------------------------------------------------------------- MAVLink URLs
@pytest.mark.parametrize("argv, needle", [
    (["--mavlink", "bogus:thing"], "--mavlink 'bogus:thing' is not a MAVLink URL"),
    (["--mavlink", "udpin:127.0.0.1:24600", "--mavlink-out", "bogus"],
     "--mavlink-out 'bogus' is not a MAVLink URL"),
    (["--mavlink", "tcp:127.0.0.1:notaport"], "--mavlink 'tcp:127.0.0.1:notaport': tcp needs HOST:PORT"),
    (["--mavlink", "udpin:127.0.0.1:70000"], "port in 0..65535"),
    (["--mavlink", "/dev/ttyAMA0,fast"], "baud rate 'fast' is not a number"),
])
def test_a_malformed_mavlink_url_exits_2_naming_the_flag(argv, needle):
    # (a process of its own: before the check, these were retried for ever)
    out = _companion("run", *argv, timeout=30)
    assert out.returncode == 2 and needle in out.stderr, out.stderr[-2000:]


def test_a_link_that_does_not_open_yet_is_retried_naming_the_url_that_failed(tmp_path):
    mav_port, zenoh_port = free_ports()
    missing = f"/dev/companion-test-missing-{mav_port},57600"
    service = start_service(tmp_path, mav_port, write_config(tmp_path, zenoh_port),
                            "--mavlink-out", missing)
    try:
        deadline = time.monotonic() + 30
        while (tmp_path / "service.stderr").read_text().count("retrying") < 2:
            assert service.poll() is None, (tmp_path / "service.stderr").read_text()[-2000:]
            assert time.monotonic() < deadline, (tmp_path / "service.stderr").read_text()[-2000:]
            time.sleep(0.2)
    finally:
        code = stop(service)
    stderr = (tmp_path / "service.stderr").read_text()
    assert code == 0
    assert f"cannot open --mavlink-out {missing}" in stderr
    assert f"cannot open --mavlink udpin:127.0.0.1:{mav_port}" not in stderr


# ------------------------------------------------------------- other values
@pytest.mark.parametrize("argv, needle", [
    (["replay", "LOG", "--realtime", "--speed", "-1"], "--speed must be a finite number > 0"),
    (["replay", "LOG", "--realtime", "--speed", "nan"], "--speed must be a finite number > 0"),
    (["replay", "LOG", "--realtime", "--speed", "0"], "--speed must be a finite number > 0"),
    (["replay", "LOG", "--out", "OUT", "--jobs", "0"], "--jobs must be >= 1"),
    (["replay", "LOG", "--out", "OUT", "--jobs", "-2"], "--jobs must be >= 1"),
    (["replay", "LOG", "--realtime", "--mavlink-out", "bogus"], "is not a MAVLink URL"),
    # (host '//127.0.0.1': it sent nothing, rc 0)
    (["replay", "LOG", "--realtime", "--mavlink-out", "udpout://127.0.0.1:25655"], "no '//'"),
    (["run", "--mavlink", "/dev/ttyAMA0:921600"], "use DEVICE,BAUD"),  # was retried as UDP
    (["--log-level", "VERBOSE", "replay", "LOG", "--out", "OUT"], "--log-level must be one of"),
    (["dashboard", "--once", "--connect", "tcp/127.0.0.1:notaport"], "tcp needs HOST:PORT"),
    (["dashboard", "--once", "--connect", "tcp/127.0.0.1:99999"], "tcp needs HOST:PORT"),
    (["dashboard", "--once", "--stale-s", "nan"], "--stale-s must be a finite number > 0"),
])
def test_an_out_of_range_value_exits_2_with_a_message(argv, needle, tmp_path):
    log = str(require(ALFA_TLOG))
    argv = [log if a == "LOG" else str(tmp_path / "o") if a == "OUT" else a for a in argv]
    # (a process of its own: before the checks, some ran as another value)
    out = _companion(*argv, timeout=30)
    assert out.returncode == 2 and needle in out.stderr, out.stderr[-2000:]
    assert not (tmp_path / "o").exists()


def test_replay_help_names_every_log_format():
    from companion.cli import build_parser

    sub = build_parser()._subparsers._group_actions[0].choices["replay"]
    assert ".tlog, .bin or .ulg" in sub.format_help()


# ------------------------------------------------------------- Ctrl-C
def test_ctrl_c_during_a_replay_keeps_its_output_and_a_summary_marked_interrupted(tmp_path):
    log = require(ALFA_TLOG)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "companion.cli", "replay", str(log),
                             "--out", str(out), "--no-progress"], cwd=REPO, env=env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    # the first estimates rows are on disk: the replay is in its main loop
    while not (out / "estimates.csv").exists() or (out / "estimates.csv").stat().st_size < 2000:
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.005)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr[-2000:]
    assert "Traceback" not in stderr and "interrupted" in stderr.splitlines()[-1]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True
    rows = (out / "estimates.csv").read_text().splitlines()
    assert summary["rows"] == len(rows) - 1 > 0  # every row written is counted, none cut
    assert summary["flight_duration_s"] < 130.0  # the log has 132 s: stopped early


def test_ctrl_c_during_a_folder_replay_exits_130_without_a_traceback(tmp_path):
    log = require(ALFA_TLOG)
    folder = tmp_path / "logs"
    folder.mkdir()
    for name in ("a.tlog", "b.tlog"):
        (folder / name).symlink_to(log)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "companion.cli", "replay", str(folder),
                             "--out", str(out), "--no-progress", "--jobs", "1"], cwd=REPO,
                            env=env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 90
    # a log under way (its first rows on disk): inside run_batch
    while not any(p.stat().st_size > 2000 for p in out.glob("*/estimates.csv")):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.005)
    proc.send_signal(signal.SIGINT)
    _stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr[-2000:]
    assert "Traceback" not in stderr and "interrupted" in stderr.splitlines()[-1], stderr[-2000:]
