"""Test and benchmark support: free loopback ports, the service / fake autopilot /
Zenoh watcher as separate processes, a MAVLink client (no tests here).

Used by the service tests (through ``tests/test_service_helpers.py``) and by
``benchmarks/bench_load.py`` and ``bench_restart.py``. Needs a source checkout:
the processes run from the repository root.
"""


from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def free_port(kind=socket.SOCK_DGRAM) -> int:
    """A port the OS just handed out on 127.0.0.1 (unique per test)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_ports():
    """(udp port for MAVLink, tcp port for Zenoh)."""
    return free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_STREAM)


def env():
    e = dict(os.environ)
    e["PYTHONPATH"] = str(REPO) + os.pathsep + e.get("PYTHONPATH", "")
    e["PYTHONUNBUFFERED"] = "1"
    return e


def write_config(tmp_path: Path, zenoh_port: int, extra: str = "",
                 attitude_output: str = "always") -> Path:
    """A service config on these ports; ATTITUDE "always" (most tests read it while the
    log's AHRS is healthy), the deployment tests use the default "fallback"."""
    path = tmp_path / "companion.toml"
    path.write_text(f"""
[service]
named_value_rate_hz = 2.0
snapshot_rate_hz = 5.0
attitude_output = "{attitude_output}"
{extra}
[zenoh]
listen = "tcp/127.0.0.1:{zenoh_port}"
""")
    return path


def start_service(tmp_path: Path, mav_port: int, config: Path, *more, extra_env=None):
    err = open(tmp_path / "service.stderr", "w")
    cmd = [sys.executable, "-m", "companion.cli", "--log-level", "INFO", "run",
           "--mavlink", f"udpin:127.0.0.1:{mav_port}", "--config", str(config), *more]
    e = env()
    e.update(extra_env or {})
    return subprocess.Popen(cmd, cwd=REPO, env=e, stdout=subprocess.DEVNULL, stderr=err)


def start_fake_autopilot(log: Path, mav_port: int, report: Path, *more):
    cmd = [sys.executable, "-m", "companion.service.fake_autopilot", str(log),
           "--to", f"127.0.0.1:{mav_port}", "--report", str(report), *more]
    return subprocess.Popen(cmd, cwd=REPO, env=env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)


def start_zenoh_watch(zenoh_port: int, out: Path, timeout_s: float = 40.0):
    cmd = [sys.executable, "-m", "companion.service.zenoh_watch",
           "--connect", f"tcp/127.0.0.1:{zenoh_port}", "--until-gone",
           "--timeout", str(timeout_s), "--out", str(out)]
    return subprocess.Popen(cmd, cwd=REPO, env=env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)


def wait_tcp(port: int, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return True
        except OSError:
            time.sleep(0.1)
    return False


def wait_udp_bound(port: int, timeout_s: float) -> bool:
    """Until something on this machine listens on UDP ``port`` (Linux /proc/net/udp)."""
    deadline = time.monotonic() + timeout_s
    needle = f":{port:04X} "
    while time.monotonic() < deadline:
        try:
            if any(needle in line.split()[1] + " " for line in
                   Path("/proc/net/udp").read_text().splitlines()[1:]):
                return True
        except (OSError, IndexError):
            return True  # cannot tell here: carry on
        time.sleep(0.1)
    return False


def stop(proc, timeout_s: float = 10.0):
    """SIGTERM, wait; SIGKILL if it hangs. Returns the exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
    return proc.returncode


class Client:
    """A pymavlink ground-station-like client on the service's udpin port."""

    def __init__(self, mav_port: int, key: bytes = None):
        from mavlink_bridge import dialect

        mavutil = dialect.use()
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{mav_port}", source_system=255,
                                               source_component=190, dialect=dialect.NAME)
        from mavlink_bridge.link import _enlarge_udp_buffer

        _enlarge_udp_buffer(self.conn)
        if key is not None:
            self.conn.setup_signing(key, sign_outgoing=True)
        self.mavlink = dialect.mavlink

    def hello(self):
        """Make the service's udpin know us (it answers everyone who sent to it)."""
        m = self.mavlink
        self.conn.mav.heartbeat_send(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def collect(self, seconds: float, until=None):
        """All messages for ``seconds`` (or until ``until(msgs)`` is true)."""
        out = []
        deadline = time.monotonic() + seconds
        next_hello = 0.0
        while time.monotonic() < deadline:
            if time.monotonic() >= next_hello:
                self.hello()
                next_hello = time.monotonic() + 0.5
            msg = self.conn.recv_match(blocking=True, timeout=0.1)
            if msg is not None and msg.get_type() != "BAD_DATA":
                out.append(msg)
                if until is not None and len(out) % 20 == 0 and until(out):
                    break
        return out

    def close(self):
        self.conn.close()
