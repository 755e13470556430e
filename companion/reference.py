"""Old home of the virtual channel list, now :data:`companion.channels.VIRTUAL_CHANNELS`.

Kept only while ``estimators/frontend.py`` imports it from here; delete this module
once that import reads ``from ..channels import VIRTUAL_CHANNELS, VIRTUAL_LABELS``.
"""

from .channels import VIRTUAL_CHANNELS, VIRTUAL_LABELS

__all__ = ["VIRTUAL_CHANNELS", "VIRTUAL_LABELS"]
