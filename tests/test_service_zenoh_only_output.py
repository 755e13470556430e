"""``--source mavsdk`` without ``--mavlink-out`` has Zenoh as its only output: when that
session cannot open (a port in use), the service exits 1 (systemd restarts it) instead
of running with no output at all. A real busy port, a real Zenoh session attempt."""

from __future__ import annotations

import socket
import subprocess
import sys

from test_service_helpers import REPO, env


def test_a_failed_zenoh_session_as_the_only_output_exits_1(tmp_path):
    busy = socket.socket(socket.AF_INET, socket.SOCK_STREAM)  # another process's listener
    busy.bind(("127.0.0.1", 27741))
    busy.listen()
    config = tmp_path / "c.toml"
    config.write_text('[zenoh]\nlisten = "tcp/127.0.0.1:27741"\n')
    try:
        out = subprocess.run([sys.executable, "-m", "companion.cli", "run", "--source", "mavsdk",
                              "--mavlink", "udpin://127.0.0.1:25741", "--config", str(config)],
                             cwd=REPO, env=env(), capture_output=True, text=True, timeout=60)
    finally:
        busy.close()
    assert out.returncode == 1, out.stderr[-2000:]
    assert "no output at all" in out.stderr and "Traceback" not in out.stderr, out.stderr[-2000:]
