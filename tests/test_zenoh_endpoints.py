"""Zenoh endpoints and session errors at start-up: a value that can never work exits 2
(``endpoint_problem``, a session error that is not a bind/connect failure), one that
may pass (a port in use) only loses Zenoh. Real Zenoh sessions on 277xx ports."""

from __future__ import annotations

import json
import socket

import pytest
import zenoh

from companion.service.config import endpoint_problem
from companion.service.zenoh_feed import ZenohConfigError, session_error_passes, zenoh_config


@pytest.mark.parametrize("endpoint", [
    "tcp/127.0.0.1:7447", "udp/0.0.0.0:7447", "tls/localhost:7447", "quic/[::1]:7447",
    "ws/127.0.0.1:7447", "tcp/127.0.0.1:27614?prio=1-7",  # locator metadata (F7)
    "tcp/127.0.0.1:7447#iface=lo", "tcp/127.0.0.1:7447?rel=1#so_sndbuf=65000",
    "unixsock-stream//tmp/zenoh.sock", "serial//dev/ttyUSB0#baudrate=115200",
])
def test_zenoh_endpoint_forms_pass(endpoint):
    assert endpoint_problem(endpoint) == ""


@pytest.mark.parametrize("endpoint, needle", [
    ("tpc/127.0.0.1:27602", "unknown Zenoh protocol 'tpc'"),
    ("tcp/127.0.0.1:notaport", "port in 0..65535"),
    ("tcp/127.0.0.1?prio=1-7", "port in 0..65535"),  # (the port is not in the metadata)
    ("127.0.0.1:7447", "not a Zenoh endpoint"),
])
def test_a_zenoh_endpoint_that_can_never_work_is_refused(endpoint, needle):
    assert needle in endpoint_problem(endpoint)


def test_endpoints_in_a_zenoh_config_file_are_checked(tmp_path):
    for key, value in (("listen", ["tcp/127.0.0.1:notaport"]),
                       ("connect", {"peer": ["tpc/127.0.0.1:27711"]})):
        path = tmp_path / f"{key}.json5"
        path.write_text(json.dumps({"mode": "peer", key: {"endpoints": value}}))
        with pytest.raises(ZenohConfigError, match=f"{key}/endpoints"):
            zenoh_config(str(path), "", "--zenoh-config")
    good = tmp_path / "good.json5"
    good.write_text(json.dumps({"mode": "peer", "listen": {"endpoints": ["tcp/127.0.0.1:27712?prio=1-7"]}}))
    assert zenoh_config(str(good), "", "--zenoh-config") is not None


def _open_error(endpoint: str) -> Exception:
    conf = zenoh_config(None, endpoint)
    try:
        zenoh.open(conf).close()
    except Exception as exc:  # zenoh's ZError
        return exc
    pytest.fail(f"{endpoint}: the session opened")


def test_a_port_in_use_passes_an_unsupported_link_never_will():
    busy = socket.socket(socket.AF_INET, socket.SOCK_STREAM)  # another process's listener
    busy.bind(("127.0.0.1", 27713))
    busy.listen()
    try:
        assert session_error_passes(_open_error("tcp/127.0.0.1:27713"))
    finally:
        busy.close()
    # a protocol this Zenoh build lacks, a TLS listener without its key: never work
    assert not session_error_passes(_open_error("vsock/VMADDR_CID_ANY:27714"))
    assert not session_error_passes(_open_error("tls/127.0.0.1:27715"))
