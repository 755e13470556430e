"""What a signal validator judges and what it reports: the flag names, the spec
(thresholds per signal) and the result of one check (``validators.py`` does the
judging)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

NO_DATA = "no_data"
TIMEOUT = "timeout"
STALE = "stuck"
NON_FINITE = "non_finite"
OUT_OF_RANGE = "out_of_range"
HIGH_NOISE = "high_noise"
HIGH_ERRDENSITY = "high_error_density"

#: flags that fail a sensor at once (hard failures); the rest need persistence
HARD_FLAGS = frozenset({TIMEOUT, STALE, NON_FINITE, OUT_OF_RANGE})
SOFT_FLAGS = frozenset({HIGH_NOISE, HIGH_ERRDENSITY})


@dataclass(frozen=True)
class ValidatorSpec:
    """How one signal is judged. Units are those of the signal's values."""

    #: timeout = clamp(timeout_factor · median sample interval, min, max)
    timeout_factor: float = 4.0
    min_timeout_s: float = 0.3
    max_timeout_s: float = 1.2
    #: slow streams: the timeout is at least interval_factor × the median interval
    #: and quantile_factor × the 90th percentile interval, up to cap_timeout_s
    interval_factor: float = 2.0
    quantile_factor: float = 1.5
    cap_timeout_s: float = 5.0
    #: stuck: this many consecutive repeats (identical to the previous sample) ...
    stuck_repeats: int = 3
    #: ... held at least this long (and stuck_run_factor × the longest recent run
    #: of repeats that ended by itself: sample-and-hold streams)
    stuck_min_s: float = 0.3
    stuck_run_factor: float = 3.0
    #: two samples are "identical" when every component differs by <= this
    stuck_eps: float = 0.0
    #: a repeat only counts while max |value| >= this (a resting zero is not stuck)
    stuck_min_abs: float = 0.0
    #: physical range: one bound for every component, or a tuple of per-component
    #: bounds (None = unbounded)
    low: Optional[object] = None
    high: Optional[object] = None
    #: range of the vector norm (None = unchecked)
    norm_low: Optional[float] = None
    norm_high: Optional[float] = None
    #: noise: flagged when RMS(high-passed) > noise_ratio · baseline and > noise_floor
    noise_ratio: float = 4.0
    noise_floor: float = 0.0
    #: samples in the running median of the high-passed signal
    noise_window: int = 25
    baseline_tau_s: float = 60.0
    #: signal time before the noise baseline is trusted
    noise_warmup_s: float = 15.0
    errdensity_window: int = 20
    #: consecutive bad samples before NON_FINITE / OUT_OF_RANGE becomes a hard finding
    bad_run: int = 2


@dataclass(frozen=True)
class ValidatorResult:
    """Confidence and flags of one signal at one time."""

    confidence: float
    flags: Tuple[str, ...]
    noise_rms: Optional[float] = None
    noise_baseline: Optional[float] = None

    @property
    def hard(self) -> Tuple[str, ...]:
        return tuple(f for f in self.flags if f in HARD_FLAGS)

    @property
    def soft(self) -> Tuple[str, ...]:
        return tuple(f for f in self.flags if f in SOFT_FLAGS)
