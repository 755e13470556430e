"""The hardware AHRS as a provider: the autopilot's attitude, while it is fresh.

This is the spine's minimal frontend: the virtual attitude is the autopilot's own
attitude when one arrived within ``max_age_s``, otherwise empty. The analytical
frontend (``companion.estimators``) replaces it with a full fallback chain.
"""

from __future__ import annotations

from .channels import Channel
from .core import Component, EpochFrame

VIRTUAL_CHANNELS = (
    Channel("roll", "rad", "virtual roll: the chosen provider's value", "roll", "v_roll"),
    Channel("pitch", "rad", "virtual pitch: the chosen provider's value", "pitch", "v_pitch"),
    Channel("heading", "rad_2pi", "virtual heading (true), 0-360", "yaw", "v_hdg"),
    Channel("track", "rad_2pi", "virtual track over ground, 0-360", None, "v_track"),
    Channel("groundspeed", "m_s", "virtual ground speed", None, "v_gs"),
)
VIRTUAL_LABELS = ("roll_source", "pitch_source", "heading_source")


class AhrsPassthrough(Component):
    name = "ahrs_passthrough"
    channels = VIRTUAL_CHANNELS
    labels = VIRTUAL_LABELS

    def __init__(self, max_age_s: float = 0.6):
        self.max_age_s = max_age_s

    def epoch(self, frame: EpochFrame) -> None:
        cache = frame.cache
        ahrs = cache.fresh(cache.ahrs, frame.time_s, self.max_age_s)
        if ahrs is not None and frame.usable("ahrs"):
            frame.values.update(roll=ahrs.roll_rad, pitch=ahrs.pitch_rad, heading=ahrs.yaw_rad)
            for label in VIRTUAL_LABELS:
                frame.labels[label] = "ahrs"
        gps = cache.fresh(cache.gps, frame.time_s, 1.0)
        if gps is not None and gps.has_fix and frame.usable("gps"):
            frame.values.update(track=gps.course_rad, groundspeed=gps.ground_speed_m_s)
