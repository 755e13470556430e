"""Every link URL form ``pymavlink.mavutil.mavlink_connection`` accepts passes
``url_problem`` (refused before opening, exit 2) and only the ones it would misread are
refused, each with a hint; a URL pymavlink itself refuses names its flag. Real pymavlink,
real loopback sockets (ports 257xx)."""

from __future__ import annotations

import socket

import pytest

from mavlink_bridge import dialect
from mavlink_bridge.connection_url import url_problem
from mavlink_bridge.link import MavLink

ACCEPTED = [
    "udpin:0.0.0.0:14550", "udpin::14550", "udpout:10.0.0.2:14550", "udp:0.0.0.0:14550",
    "udpbcast:192.168.1.255:14550", "tcp:localhost:5760", "tcpin:0.0.0.0:5760",
    "127.0.0.1:14550", "0.0.0.0:14550", "localhost:14550",  # pymavlink's legacy UDP input
    "uds:/run/ardupilot.sock", "unix:/tmp/mav.sock", "ws:127.0.0.1:5760",
    "wss:example.org:443:/mavlink", "wsserver:0.0.0.0:5760", "mcast:", "mcast:14550",
    "mcast:239.255.145.50:14550", "/dev/ttyACM0", "/dev/ttyACM0,115200", "COM3",
    "COM3,57600", "com10,921600", r"\\.\COM10",
    "/dev/serial/by-id/usb-ArduPilot_Pixhawk1_1F0035000F51353433373439-if00,115200",
]

REFUSED = [
    ("udpout://127.0.0.1:25655", "no '//'"),  # host '//127.0.0.1': sent nothing
    ("udpin://0.0.0.0:14550", "no '//'"),
    ("ws://127.0.0.1:5760", "no '//'"),
    ("/dev/ttyAMA0:921600", "use DEVICE,BAUD"),  # MAVSDK style: pymavlink's UDP
    ("/dev/serial/by-path/pci-0000:00:14.0-usb-0:1:1.0-port0,57600", "by-id"),
    ("tcp:[::1]:25611", "no IPv6"),
    ("tcp:host:port", "port in 0..65535"),
    ("udpin:127.0.0.1:70000", "port in 0..65535"),
    ("mcast:239.255.145.50:99999", "port in 0..65535"),
    ("uds:", "socket's path"),
    ("udpn:0.0.0.0:14550", "is not a MAVLink URL"),
    ("bogus:thing", "is not a MAVLink URL"),
    ("ttyACM0", "is not a MAVLink URL"),
    ("/dev/ttyUSB0,fast", "baud rate 'fast'"),
    (" udpin:0.0.0.0:14550", "blanks"),
]


@pytest.mark.parametrize("url", ACCEPTED)
def test_every_form_pymavlink_accepts_passes(url):
    assert url_problem(url) == ""


@pytest.mark.parametrize("url, hint", REFUSED)
def test_a_form_pymavlink_would_misread_is_refused_with_a_hint(url, hint):
    problem = url_problem(url)
    assert hint in problem and repr(url) in problem, problem


def _free_udp_port() -> int:
    for port in range(25700, 25800):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    pytest.fail("no free UDP port in 25700..25799")


def test_a_bare_host_port_is_pymavlinks_udp_input_and_receives():
    port = _free_udp_port()
    url = f"127.0.0.1:{port}"
    assert url_problem(url) == ""
    link = MavLink(url, system_id=1)
    try:
        assert isinstance(link.conn, dialect.use().mavudp) and link.conn.udp_server
        mav = dialect.mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
        frame = mav.heartbeat_encode(2, 3, 0, 0, 4).pack(mav)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            tx.sendto(frame, ("127.0.0.1", port))
            msg = link.recv(2.0)
        assert msg is not None and msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == 7
    finally:
        link.close()


@pytest.mark.parametrize("flags, first", [(("--mavlink", "--mavlink-out"), "--mavlink"),
                                          (("--mavlink-out", "--mavlink-out"), "--mavlink-out")])
def test_a_url_pymavlink_refuses_names_its_flag_and_url(flags, first):
    # (url_problem refuses it first; this is the open's own guard behind it)
    with pytest.raises(ValueError) as err:
        MavLink("tcp:[::1]:25611", flags=flags)
    assert str(err.value).startswith(f"{first} 'tcp:[::1]:25611': "), err.value
    port = _free_udp_port()
    with pytest.raises(ValueError) as err:
        MavLink(f"udpin:127.0.0.1:{port}", outputs=["udpout:[::1]:25612"], flags=flags)
    assert str(err.value).startswith("--mavlink-out 'udpout:[::1]:25612': "), err.value
