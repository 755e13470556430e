"""Connection strings of the live link: a serial device with its baud rate, and a
clear message where pyserial is missing."""

from __future__ import annotations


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
