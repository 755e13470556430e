"""Output channels: one named, unit-tagged value per estimator output.

Components declare the channels they write; every sink (CSV, MAVLink
NAMED_VALUE_FLOAT, Zenoh JSON, reports) is generated from this registry, so a new
estimator needs no new plumbing. Values travel in SI/radians; the CSV edge converts
to degrees and names the column with its unit suffix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

#: unit -> (CSV column suffix, SI -> edge conversion factor)
UNIT_SUFFIX = {
    "rad": ("deg", 180.0 / math.pi),  # signed angle, shown in (-180, 180]
    "rad_2pi": ("deg", 180.0 / math.pi),  # heading-like angle, shown in [0, 360)
    "rad_s": ("deg_s", 180.0 / math.pi),
    "m_s": ("m_s", 1.0),
    "m": ("m", 1.0),
    "hz": ("hz", 1.0),
    "s": ("s", 1.0),
    "m_s2": ("m_s2", 1.0),
    "1": ("", 1.0),  # dimensionless, flags and counts
}


@dataclass(frozen=True)
class Channel:
    """One output value.

    ``name`` is the column stem (``pitch_accel``); ``reference`` names the recorded
    attitude axis it is scored against (``roll``/``pitch``/``yaw``) or ``None``.
    ``short`` is the MAVLink NAMED_VALUE name (at most 10 characters).
    """

    name: str
    unit: str
    description: str
    reference: Optional[str] = None
    short: Optional[str] = None

    def __post_init__(self) -> None:
        if self.unit not in UNIT_SUFFIX:
            raise ValueError(f"channel {self.name}: unknown unit {self.unit!r}")
        if self.short is not None and len(self.short) > 10:
            raise ValueError(f"channel {self.name}: MAVLink name {self.short!r} > 10 chars")

    @property
    def column(self) -> str:
        suffix, _ = UNIT_SUFFIX[self.unit]
        return f"{self.name}_{suffix}" if suffix else self.name

    def to_edge(self, value: Optional[float]) -> Optional[float]:
        """SI value -> the unit of the CSV/report edge (degrees for angles)."""
        if value is None or not math.isfinite(value):
            return None
        _, factor = UNIT_SUFFIX[self.unit]
        out = value * factor
        if self.unit == "rad_2pi":
            out %= 360.0
        elif self.unit == "rad":
            out = (out + 180.0) % 360.0 - 180.0
        return out


class ChannelRegistry:
    """Ordered set of channels; names are unique."""

    def __init__(self) -> None:
        self._channels: dict[str, Channel] = {}

    def add(self, channel: Channel) -> Channel:
        existing = self._channels.get(channel.name)
        if existing is not None and existing != channel:
            raise ValueError(f"channel {channel.name} declared twice differently")
        self._channels[channel.name] = channel
        return channel

    def extend(self, channels) -> None:
        for channel in channels:
            self.add(channel)

    def __iter__(self):
        return iter(self._channels.values())

    def __contains__(self, name: str) -> bool:
        return name in self._channels

    def __getitem__(self, name: str) -> Channel:
        return self._channels[name]

    def __len__(self) -> int:
        return len(self._channels)


#: the public virtual outputs every frontend writes (the chosen provider's value)
VIRTUAL_CHANNELS = (
    Channel("roll", "rad", "virtual roll: the chosen provider's value", "roll", "v_roll"),
    Channel("pitch", "rad", "virtual pitch: the chosen provider's value", "pitch", "v_pitch"),
    Channel("heading", "rad_2pi", "virtual heading (true), 0-360", "yaw", "v_hdg"),
    Channel("track", "rad_2pi", "virtual track over ground, 0-360", None, "v_track"),
    Channel("groundspeed", "m_s", "virtual ground speed", None, "v_gs"),
)
#: the label channels naming the provider behind each virtual attitude output
VIRTUAL_LABELS = ("roll_source", "pitch_source", "heading_source")
