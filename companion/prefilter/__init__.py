"""Adaptive variable-bandwidth pre-filter for inertial data (Alam thesis ch. 4, ch. 8).

Stable entry point::

    from companion.prefilter import AdaptivePrefilter
    f = AdaptivePrefilter(sample_rate_hz=43.0)
    y = f.filter(x)            # continues the stream on every call
    f.bandwidth_hz, f.delay_s  # in force after the last sample

See ``docs/prefilter.md``.
"""

from .adaptive import AdaptivePrefilter, PrefilterOutput
from .config import PrefilterConfig
from .design import BankConfig, BankFilter, FilterBank, design_bank, wavelet_lowpass
from .frequency import SlidingSineFit, direct_sse, preset_frequencies

__all__ = ["AdaptivePrefilter", "BankConfig", "BankFilter", "FilterBank", "PrefilterConfig",
           "PrefilterOutput", "SlidingSineFit", "design_bank", "direct_sse",
           "preset_frequencies", "wavelet_lowpass"]
