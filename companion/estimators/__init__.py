"""Analytical-redundancy estimators (Kosacki & Tomczyk §2.1–2.7) and the virtual-sensor frontend.

One module per estimator; :mod:`.signals` holds the shared derivatives and
helpers; :mod:`.inputs` builds each epoch's inputs, :mod:`.selector` picks the
provider per quantity and :mod:`.frontend` runs them as one pipeline component.
"""

from .base import Estimate, Estimator, Inputs
from .config import EstimatorsConfig
from .frontend import VirtualSensorFrontend, build_frontend

__all__ = ["Estimate", "Estimator", "EstimatorsConfig", "Inputs", "VirtualSensorFrontend",
           "build_frontend"]
