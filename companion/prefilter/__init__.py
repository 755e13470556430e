"""Adaptive variable-bandwidth pre-filter for inertial data (Alam thesis ch. 4, ch. 8).

Stable entry point::

    from companion.prefilter import AdaptivePrefilter
    f = AdaptivePrefilter(sample_rate_hz=43.0)
    y = f.filter(x)            # continues the stream on every call
    f.bandwidth_hz, f.delay_s  # in force after the last sample

See ``docs/prefilter.md``.
"""

from ..lazy_names import lazy_getattr

#: public name -> module; loaded on first use (PEP 562, as :mod:`companion.ekf`) so that
#: reading the config (``companion.prefilter.config``) does not import scipy.stats
_LAZY = {"AdaptivePrefilter": ".adaptive", "PrefilterOutput": ".adaptive",
         "PrefilterConfig": ".config", "BankConfig": ".design", "BankFilter": ".design",
         "FilterBank": ".design", "design_bank": ".design", "wavelet_lowpass": ".design",
         "SlidingSineFit": ".frequency", "direct_sse": ".frequency",
         "preset_frequencies": ".frequency"}

__all__ = sorted(_LAZY)

__getattr__ = lazy_getattr(__name__, _LAZY)
