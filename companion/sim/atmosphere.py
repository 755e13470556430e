"""Atmosphere set-up for JSBSim: a steady wind that changes with altitude, and
JSBSim's own MIL-F-8785C (Dryden) turbulence from calm to moderate/severe."""

from __future__ import annotations

import math
from typing import Sequence, Tuple

import numpy as np

from .scenario import TURBULENCE_LEVELS, AtmosphereSection, WindLayer

FT = 0.3048
KT = 0.514444


class WindProfile:
    """Steady wind, linearly interpolated in altitude (held constant outside the layers).

    Layers give the direction the wind blows *from*; :meth:`ned` returns the velocity
    of the air mass (blowing *towards*), which is what JSBSim's wind-north/east take.
    """

    def __init__(self, layers: Sequence[WindLayer]):
        layers = sorted(layers, key=lambda l: l.alt_msl_m)
        self.alt = np.array([l.alt_msl_m for l in layers], dtype=float)
        north = [-l.speed_m_s * math.cos(math.radians(l.from_deg)) for l in layers]
        east = [-l.speed_m_s * math.sin(math.radians(l.from_deg)) for l in layers]
        self.north = np.array(north, dtype=float)
        self.east = np.array(east, dtype=float)

    def ned(self, alt_msl_m: float) -> Tuple[float, float]:
        if self.alt.size == 0:
            return 0.0, 0.0
        # interpolate the vector components, so a veering wind turns smoothly
        return (float(np.interp(alt_msl_m, self.alt, self.north)),
                float(np.interp(alt_msl_m, self.alt, self.east)))


def configure_turbulence(fdm, atmosphere: AtmosphereSection, seed: int) -> None:
    """Select JSBSim's Milspec Dryden turbulence (turb-type 3) at a severity level.

    MIL-F-8785C: the low-altitude intensity follows the wind at 20 ft (15/30/45 kt for
    light/moderate/severe); above 2000 ft the probability-of-exceedance table is
    indexed by ``severity`` (1 light, 3 moderate, 5 severe).
    """
    turb_type, severity, w20_kt = TURBULENCE_LEVELS[atmosphere.turbulence]
    fdm["atmosphere/turb-type"] = turb_type
    if turb_type:
        fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = w20_kt * KT / FT
        fdm["atmosphere/turbulence/milspec/severity"] = severity
