"""Sensor health: per-signal validators, cross-checks, voting/isolation, state machines.

Public entry points: :class:`HealthMonitor` (the pipeline component, added last),
:class:`HealthConfig` (config section ``[health]``), :func:`bitmask.encode` /
:func:`bitmask.decode`. See ``docs/health.md``.
"""

from .bitmask import decode as decode_bitmask, encode as encode_bitmask
from .component import HEALTH_CHANNELS, HealthMonitor, build_health
from .config import HealthConfig

__all__ = ["HEALTH_CHANNELS", "HealthConfig", "HealthMonitor", "build_health",
           "decode_bitmask", "encode_bitmask"]
