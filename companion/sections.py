"""The application's config sections: importing this registers every section a
config file may hold, the core components' and the live service's.

:mod:`companion.config` imports it when it first builds a configuration, so the
core modules never import :mod:`companion.service` themselves. The estimators and
the EKF register their sections in their own ``config`` modules; the health
monitor's, the pre-filter's and the service's are registered here until their
packages do it themselves (the same one line each).
"""

from __future__ import annotations

from .config import register_section
from .ekf import config as _ekf_config  # registers [ekf] itself
from .estimators import config as _estimators_config  # registers [estimators] itself
from .health.config import HealthConfig
from .prefilter.config import PrefilterConfig
from .service.config import ServiceConfig, ZenohSectionConfig

register_section("service", ServiceConfig, order=40)
register_section("zenoh", ZenohSectionConfig, order=41)
register_section("health", HealthConfig, order=60)
register_section("prefilter", PrefilterConfig, order=70)

__all__ = ["_ekf_config", "_estimators_config"]  # imported for their registration
