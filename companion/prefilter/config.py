"""``[prefilter]`` configuration section (thesis ch. 4 / ch. 8 pre-filter)."""

from __future__ import annotations

from dataclasses import dataclass

from .design import BankConfig


@dataclass(frozen=True)
class PrefilterConfig:
    """The [prefilter] section: adaptive pre-filter settings (thesis ch. 4, Tables 1-2)."""
    #: run the pre-filter; when false the pipeline sees raw IMU with zero delay
    enabled: bool = True
    #: sliding window of the frequency fit (§2.1: 1 s detects down to 0.5 Hz)
    window_s: float = 1.0
    #: add a linear trend to eq. (2) so manoeuvres (ramps) are not taken for a
    #: 0.5 Hz vibration; false = the paper's model A cos + B sin + C exactly
    detrend: bool = True
    #: preset frequencies (§2.2): min_preset_hz, +step, ... up to min(max, 0.45 fs)
    preset_step_hz: float = 0.5
    min_preset_hz: float = 0.5
    max_preset_hz: float = 20.0
    #: every bank passes up to protect_hz within ±pass_ripple_db (slow attitude content)
    protect_hz: float = 0.2
    pass_ripple_db: float = 1.0
    #: the paper's rule: the chosen bank attenuates the dominant frequency >= stop_db
    stop_db: float = 15.0
    #: lowest stop edge of the bank; vibrations below it get the narrowest bank
    narrowest_stop_hz: float = 1.25
    #: successive stop edges of the adaptive banks grow by at least this factor
    bank_ratio: float = 1.2
    #: constant-bandwidth bank (gyros; accels without periodic vibration):
    #: flat to constant_pass_hz, >= stop_db from constant_stop_hz (clipped to 0.4 fs)
    constant_pass_hz: float = 2.0
    constant_stop_hz: float = 10.0
    #: sym4 wavelet levels the delay-optimal design may choose from (0 = none)
    min_wavelet_level: int = 0
    max_wavelet_level: int = 2
    #: a bandwidth switch cross-fades the two banks' outputs over this time
    fade_s: float = 0.25
    #: periodicity test: F-test false-alarm probability per window (Bonferroni over presets)
    false_alarm: float = 1e-3
    #: ... and variable bandwidth is kept while the looser test at this level holds
    hold_false_alarm: float = 0.1
    #: smallest fitted vibration amplitude that changes the accel bandwidth (m/s²)
    min_vibration_m_s2: float = 0.05
    #: below this IMU rate the pre-filter passes samples through with zero delay
    min_rate_hz: float = 20.0
    #: a timestamp gap longer than this many sample periods resets the filters
    gap_periods: float = 5.0
    #: IMU timestamps in the sample-rate line fit (rate.RateEstimator)
    rate_window: int = 64
    #: relative change of the estimated rate that triggers a re-design ...
    rate_tolerance: float = 0.1
    #: ... once it has lasted this long (s): jitter and late samples never re-design
    rate_change_s: float = 2.0
    #: block processing: raw samples are filtered in blocks of max(1, floor(block_s ·
    #: rate)) samples and each output is published block - 1 periods later, that
    #: latency added to the reported delays (0 = per sample, no added latency)
    block_s: float = 0.0
    #: one sample at a time (live, block = 1) through the compiled kernels
    #: (prefilter/kernels.py, numba); false = the numpy path (same outputs, the FIR
    #: to rounding; ~10x the CPU per sample)
    compiled: bool = True
    #: replay only: the pre-filter filters windows of this many seconds of the log
    #: at once (the samples are known ahead; same outputs, no latency); 0 = off
    replay_lookahead_s: float = 1.0

    def __post_init__(self) -> None:
        positive = ("window_s", "preset_step_hz", "min_preset_hz", "max_preset_hz",
                    "protect_hz", "pass_ripple_db", "stop_db", "narrowest_stop_hz",
                    "constant_pass_hz", "constant_stop_hz", "min_rate_hz", "gap_periods",
                    "rate_tolerance")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("false_alarm", "hold_false_alarm"):
            if not 0.0 < getattr(self, name) < 1.0:
                raise ValueError(f"{name} must be in (0, 1), got {getattr(self, name)!r}")
        if self.fade_s < 0 or self.min_vibration_m_s2 < 0:
            raise ValueError("fade_s and min_vibration_m_s2 must be >= 0")
        if self.bank_ratio < 1.0:
            raise ValueError(f"bank_ratio must be >= 1, got {self.bank_ratio!r}")
        if not 0 <= self.min_wavelet_level <= self.max_wavelet_level <= 4:
            raise ValueError("need 0 <= min_wavelet_level <= max_wavelet_level <= 4")
        if self.rate_window < 4:
            raise ValueError(f"rate_window must be >= 4, got {self.rate_window!r}")
        if not 0.0 <= self.block_s <= 0.5:
            raise ValueError(f"block_s must be in [0, 0.5] s, got {self.block_s!r}")
        if not 0.0 <= self.replay_lookahead_s <= 60.0:
            raise ValueError(f"replay_lookahead_s must be in [0, 60] s, got {self.replay_lookahead_s!r}")
        if not self.rate_change_s >= 0:
            raise ValueError(f"rate_change_s must be >= 0, got {self.rate_change_s!r}")
        # upper bounds: beyond them the fit buffers or the bank design explode
        # (found by tests/test_fuzz_config.py)
        for name, high in (("window_s", 10.0), ("pass_ripple_db", 6.0)):
            if getattr(self, name) > high:
                raise ValueError(f"{name} must be <= {high:g}, got {getattr(self, name)!r}")
        if self.preset_step_hz < 0.05:
            raise ValueError(f"preset_step_hz must be >= 0.05, got {self.preset_step_hz!r}")
        if self.window_s * self.min_rate_hz < 8:
            raise ValueError("window_s * min_rate_hz must give at least 8 samples per window")
        if self.protect_hz >= self.narrowest_stop_hz:
            raise ValueError("protect_hz must be below narrowest_stop_hz")

    def bank_config(self) -> BankConfig:
        return BankConfig(protect_hz=self.protect_hz, stop_db=self.stop_db,
                          pass_ripple_db=self.pass_ripple_db,
                          narrowest_stop_hz=self.narrowest_stop_hz, bank_ratio=self.bank_ratio,
                          stop_grid_hz=self.preset_step_hz,
                          constant_pass_hz=self.constant_pass_hz,
                          constant_stop_hz=self.constant_stop_hz,
                          min_wavelet_level=self.min_wavelet_level,
                          max_wavelet_level=self.max_wavelet_level)
