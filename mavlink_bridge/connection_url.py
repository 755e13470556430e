"""Connection strings of the live link: a serial device with its baud rate, and a
clear message where pyserial is missing."""

from __future__ import annotations

import re


#: pymavlink's network link kinds, each ``KIND:HOST:PORT`` (``mavutil.mavlink_connection``)
NETWORK_KINDS = ("udp", "udpin", "udpout", "udpbcast", "tcp", "tcpin", "wsserver")
#: kinds whose host may be empty (listen on every interface: ``udpin::14550``)
_LISTENING = ("udpin", "tcpin", "wsserver", "udp", "")
_FORMS = ("udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT, HOST:PORT "
          "(UDP in), uds:PATH, ws:HOST:PORT, mcast: or a serial device such as "
          "/dev/ttyAMA0,921600")
#: file suffixes pymavlink reads as logs even with a ':' in the name
_LOG_SUFFIXES = ("mavlink", "log", "raw", "tlog")


def _host_port(url: str, kind: str, rest: str) -> str:
    """What is wrong with ``HOST:PORT`` as pymavlink splits it (on every ':', two parts)."""
    what = f"{kind} needs"
    parts = rest.split(":")
    if len(parts) != 2:
        if rest.startswith("[") or rest.count(":") > 2:
            return f"{url!r}: pymavlink takes no IPv6 address ({what} IPV4-OR-NAME:PORT)"
        return f"{url!r}: {what} HOST:PORT with a port in 0..65535"
    host, port = parts
    if host.startswith("/"):
        return f"{url!r}: the host {host!r} starts with '/': write {kind}:HOST:PORT, no '//'"
    if (not host and kind not in _LISTENING) or not port.isdigit() or int(port) > 65535:
        return f"{url!r}: {what} HOST:PORT with a port in 0..65535"
    return ""


def url_problem(url: str) -> str:
    r"""What is wrong with the *syntax* of a pymavlink link URL ('' if nothing): checked
    before opening, so a typo is refused at once (the caller exits 2) while a missing
    device or a refused connection is retried. Accepts what
    ``pymavlink.mavutil.mavlink_connection`` accepts, in its order, and refuses what it
    would misread (``udpout://h:p``'s host ``//h``, ``/dev/ttyAMA0:921600`` read as UDP,
    a device path with a ':' read as UDP). A serial device is an absolute path, COMn or
    ``\\.\COMn``, with an optional integer baud rate after a comma."""
    if url != url.strip():
        return f"{url!r}: leading or trailing blanks"
    kind, colon, rest = url.partition(":")
    if colon and kind in NETWORK_KINDS:
        return _host_port(url, kind, rest)
    if colon and kind in ("uds", "unix"):
        return "" if rest else f"{url!r}: {kind} needs the socket's path ({kind}:/run/mav.sock)"
    if colon and kind in ("ws", "wss"):  # ws:HOST:PORT[:RESOURCE]
        parts = rest.split(":")
        if len(parts) < 2 or parts[0].startswith("/") or not parts[1].isdigit():
            return f"{url!r}: {kind} needs {kind}:HOST:PORT[:RESOURCE] (no '//')"
        return ""
    if colon and kind == "mcast":  # mcast:[PORT | IP:PORT]
        port = [p for p in rest.split(":") if p][-1:]
        good = all(p.isdigit() and int(p) <= 65535 for p in port)
        return "" if good else f"{url!r}: mcast needs mcast:[IP:]PORT with a port in 0..65535"
    device, comma, baud = url.partition(",")
    if ":" in device and device.rsplit(".", 1)[-1].lower() not in _LOG_SUFFIXES:
        if device.startswith("/"):  # pymavlink would open it as UDP HOST:PORT
            if re.fullmatch(r"/dev/[^:]*:\d+", device):  # MAVSDK's serial:///dev/X:BAUD
                return f"{url!r}: a serial device takes its baud rate after a comma: use DEVICE,BAUD"
            return (f"{url!r}: pymavlink reads a device path with a ':' as UDP HOST:PORT: "
                    "use its /dev/serial/by-id/ link or /dev/ttyACMn instead")
        # pymavlink's legacy UDP input HOST:PORT; else a typo'd kind (udpn:h:p, bogus:x)
        return _host_port(url, "", device) and f"{url!r} is not a MAVLink URL: use {_FORMS}"
    is_device = device.startswith("/") or device.startswith("\\\\.\\") or \
        (device.upper().startswith("COM") and device[3:].isdigit())
    if not is_device:
        return f"{url!r} is not a MAVLink URL: use {_FORMS}"
    if baud and not baud.isdigit():
        return f"{url!r}: baud rate {baud!r} is not a number"
    return ""


def split_serial(url: str):
    """``/dev/ttyAMA0,921600`` -> (device, baud); other URLs -> (url, None)."""
    if "," in url and not url.split(":", 1)[0] in ("udp", "udpin", "udpout", "tcp", "tcpin", "udpbcast"):
        device, baud = url.rsplit(",", 1)
        try:
            return device, int(baud)
        except ValueError:
            raise ValueError(f"--mavlink {url!r}: baud rate {baud!r} is not a number") from None
    return url, None


def _require_pyserial(url: str) -> None:
    """A serial URL without pyserial: say so instead of pymavlink's bare ImportError."""
    try:
        import serial  # noqa: F401  (pymavlink opens serial ports with it)
    except ImportError:
        raise ValueError(f"{url}: serial links need pyserial (pip install pyserial; it is a "
                         f"dependency of companion-ar, so the install is incomplete)") from None
