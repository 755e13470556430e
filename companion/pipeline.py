"""Assembles the core from its components, in the order the core documents.

Both ``companion replay`` and ``companion run`` call :func:`build_core`, so the live
service and replay run the same pipeline.
"""

from __future__ import annotations

from typing import List

from .config import load_config
from .core import Component, Core, EpochPolicy
from .ekf import EkfComponent
from .estimators import build_frontend
from .health import HealthMonitor
from .prefilter.component import PrefilterComponent


def build_components(config) -> List[Component]:
    """The component chain: pre-filter → EKF → estimators + frontend → health."""
    components: List[Component] = []
    components.append(PrefilterComponent(config.prefilter))  # pre-filter, FIRST (issue 4)
    components.append(EkfComponent(config.ekf))  # independent AHRS (issue 6)
    frontend = build_frontend(config)
    components.append(frontend)  # estimators + virtual-sensor frontend
    # the health monitor votes the estimators' attitudes against the AHRS and the EKF
    # and must know which sensors each estimator reads (issue 17: passed in, not
    # discovered by importing the estimators)
    estimator_sensors = {e.name: tuple(e.sensors) for e in frontend.estimators}
    components.append(HealthMonitor(config.health, estimator_sensors))  # sensor health, LAST (issue 7)
    return components


def build_core(config=None) -> Core:
    config = config or load_config()
    policy = EpochPolicy(max_rate_hz=config.core.output_max_rate_hz,
                         min_rate_hz=config.core.output_min_rate_hz,
                         slow_rate_hz=config.core.slow_rate_hz)
    return Core(build_components(config), policy)
