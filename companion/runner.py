"""Old name of :mod:`companion.chain` (SampleChain), kept while
``companion/service/engine.py`` imports it from here; delete once it reads
``from ..chain import SampleChain``.
"""

from .chain import REFERENCE_SOURCES, SampleChain

__all__ = ["REFERENCE_SOURCES", "SampleChain"]
