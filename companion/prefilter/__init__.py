"""Adaptive variable-bandwidth pre-filter for inertial data (Alam thesis ch. 4, ch. 8).

Stable entry point::

    from companion.prefilter import AdaptivePrefilter
    f = AdaptivePrefilter(sample_rate_hz=43.0)
    y = f.filter(x)            # continues the stream on every call
    f.bandwidth_hz, f.delay_s  # in force after the last sample

See ``docs/prefilter.md``.
"""

import importlib

#: public name -> module; loaded on first use (PEP 562, as :mod:`companion.ekf`) so that
#: reading the config (``companion.prefilter.config``) does not import scipy.stats
_LAZY = {"AdaptivePrefilter": ".adaptive", "PrefilterOutput": ".adaptive",
         "PrefilterConfig": ".config", "BankConfig": ".design", "BankFilter": ".design",
         "FilterBank": ".design", "design_bank": ".design", "wavelet_lowpass": ".design",
         "SlidingSineFit": ".frequency", "direct_sse": ".frequency",
         "preset_frequencies": ".frequency"}

__all__ = sorted(_LAZY)


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
