"""Connection strings of the live link: a serial device with its baud rate, and a
clear message where pyserial is missing."""

from __future__ import annotations


#: pymavlink's network link kinds, each ``KIND:HOST:PORT``
NETWORK_KINDS = ("udp", "udpin", "udpout", "udpbcast", "tcp", "tcpin")
_FORMS = ("udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or a serial "
          "device such as /dev/ttyAMA0,921600")


def url_problem(url: str) -> str:
    """What is wrong with the *syntax* of a pymavlink link URL ('' if nothing): checked
    before opening, so a typo is refused at once (the caller exits 2) while a missing
    device or a refused connection is retried. A serial device is an absolute path
    (or COMn) with an optional integer baud rate."""
    kind, colon, rest = url.partition(":")
    if colon and kind == "mcast":
        return ""  # pymavlink's multicast link: its own defaults
    if colon and kind in NETWORK_KINDS:
        host, colon, port = rest.rpartition(":")
        # (an empty host listens on every interface: udpin::14550)
        no_host = not host and kind not in ("udpin", "tcpin")
        if not colon or no_host or not port.isdigit() or int(port) > 65535:
            return f"{url!r}: {kind} needs HOST:PORT with a port in 0..65535"
        return ""
    device, _, baud = url.partition(",")
    is_device = device.startswith("/") or (device.upper().startswith("COM") and device[3:].isdigit())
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
