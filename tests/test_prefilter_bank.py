"""The filter bank: attenuation rule, exact linear-phase delays, Kaiser/sym4 stages."""

import numpy as np
import pytest
import pywt
from scipy import signal

from companion.prefilter.design import (BankConfig, design_bank, kaiser_lowpass_matrix,
                                        wavelet_lowpass)
from companion.prefilter.frequency import preset_frequencies

RATES = [43.0, 50.0, 100.0]


def _response_db(taps, freqs, fs):
    _, h = signal.freqz(taps, worN=freqs, fs=fs)
    return 20 * np.log10(np.maximum(np.abs(h), 1e-12))


@pytest.mark.parametrize("fs", RATES)
def test_every_bank_meets_its_spec(fs):
    bank = design_bank(fs)
    nyq = fs / 2
    assert len(bank.filters) >= 8
    for f in bank.filters:
        low = _response_db(f.taps, np.linspace(0, 0.2, 50), fs)
        assert np.all(np.abs(low) <= 1.0), f  # 0.2 Hz passes within ±1 dB
        stop = _response_db(f.taps, np.linspace(f.stop_hz, nyq, 20000), fs)
        assert stop.max() <= -15.0, f  # >= 15 dB from the stop edge to Nyquist
        assert f.delay_s(fs) <= 0.39  # paper Table 2 worst case
        assert abs(f.taps.sum() - 1.0) < 1e-12
    # ordered narrow -> wide; the last one is the constant (gyro) bank
    assert np.all(np.diff(bank.stop_edges_hz) > 0)
    assert np.all(np.diff(bank.bandwidths_hz) > 0)
    assert bank.filters[-1].stop_hz == 10.0
    assert bank.filters[0].stop_hz <= 1.5


@pytest.mark.parametrize("fs", RATES)
def test_delays_are_exact_linear_phase(fs):
    for f in design_bank(fs).filters:
        taps = f.taps
        assert np.allclose(taps, taps[::-1], atol=1e-15)  # symmetric => linear phase
        # impulse response centroid and group delay in the passband = (len-1)/2
        impulse = np.zeros(len(taps) + 10)
        impulse[0] = 1.0
        h = signal.lfilter(taps, 1.0, impulse)
        centroid = np.sum(np.arange(len(h)) * h) / np.sum(h)
        assert centroid == pytest.approx(f.delay_samples, abs=1e-9)
        w, gd = signal.group_delay((taps, [1.0]), w=np.linspace(0.01, f.bandwidth_hz, 30), fs=fs)
        np.testing.assert_allclose(gd, f.delay_samples, atol=1e-6)


@pytest.mark.parametrize("fs", RATES)
def test_mapping_is_the_papers_rule(fs):
    """Preset p (its cell starts at p - step/2) -> the widest bank attenuating every
    frequency of the cell and above by >= 15 dB; a wider bank would not."""
    bank = design_bank(fs)
    for p in preset_frequencies(fs):
        f_low = p - 0.25
        k = bank.index_for(f_low)
        f = bank.filters[k]
        if f_low >= bank.filters[0].stop_hz:
            assert f.stop_hz <= f_low
            db = _response_db(f.taps, np.linspace(f_low, fs / 2, 4000), fs)
            assert db.max() <= -15.0
            if k + 1 < len(bank.filters):
                assert bank.filters[k + 1].stop_hz > f_low
        else:
            assert k == 0  # below every stop edge: best effort, the narrowest


def test_vibration_band_at_43hz_is_covered():
    bank = design_bank(43.0)
    for fv in np.arange(1.5, 14.01, 0.05):
        k = bank.index_for(fv)
        assert bank.filters[k].response_db([fv], 43.0)[0] <= -15.0


def test_kaiser_stage_is_firwin():
    rows = kaiser_lowpass_matrix(23, (0.0, 2.5), (1.0, 3.0), 43.0)
    ref = [signal.firwin(23, fc, window=("kaiser", b), fs=43.0) for b in (0.0, 2.5)
           for fc in (1.0, 3.0)]
    np.testing.assert_allclose(rows, ref, atol=1e-15)


def test_wavelet_stage_is_sym4_a_trous():
    h = np.asarray(pywt.Wavelet("sym4").dec_lo)
    w1 = wavelet_lowpass(1)
    np.testing.assert_allclose(w1, np.convolve(h, h[::-1]) / 2.0, atol=1e-15)  # dec ∘ rec
    for level in (1, 2, 3):
        w = wavelet_lowpass(level)
        assert len(w) == 14 * (2 ** level - 1) + 1
        assert np.allclose(w, w[::-1]) and abs(w.sum() - 1) < 1e-12
    up = np.zeros(15)
    up[::2] = h
    h2 = np.convolve(h, up)  # level-2 scaling filter, à trous
    np.testing.assert_allclose(wavelet_lowpass(2), np.convolve(h2, h2[::-1]) / 4.0, atol=1e-15)


def test_forced_wavelet_cascade_still_meets_spec():
    cfg = BankConfig(min_wavelet_level=1)
    bank = design_bank(43.0, cfg)
    for f in bank.filters:
        assert f.wavelet_level >= 1
        assert len(f.taps) == f.kaiser_taps + len(wavelet_lowpass(f.wavelet_level)) - 1
        stop = _response_db(f.taps, np.linspace(f.stop_hz, 21.5, 8000), 43.0)
        assert stop.max() <= -15.0


@pytest.mark.parametrize("fs", [20.0, 22.0, 27.5, 33.0, 60.0])
def test_bank_exists_at_odd_rates(fs):
    bank = design_bank(fs)
    assert np.all(np.diff(bank.bandwidths_hz) > 0) and np.all(np.diff(bank.stop_edges_hz) > 0)
    assert bank.delays_s.max() <= 0.39
    assert bank.filters[-1].stop_hz <= 0.4 * fs + 1e-12


@pytest.mark.parametrize("fs,delay,level", [(50.0, 12, 0), (50.0, 16, 1), (200.0, 24, 1), (200.0, 45, 2)])
def test_check_rejecting_on_a_coarse_grid_first_keeps_every_decision(fs, delay, level):
    """``_check`` looks at every 8th stop-band frequency before the whole grid; its
    mask must be that of the whole grid on every row (the candidates of one search
    step, feasible and not, plus a deep-attenuation spec)."""
    from companion.prefilter.design import (_BETAS, FilterSpec, _amplitude, _check, _grid)

    wave = wavelet_lowpass(level)
    numtaps = 2 * (delay - (len(wave) - 1) // 2) + 1
    decided = []
    for spec in (FilterSpec(0.2, 2.5), FilterSpec(0.2, 6.0), FilterSpec(0.2, 6.0, deep_db=25.0)):
        kt = kaiser_lowpass_matrix(numtaps, _BETAS, np.linspace(spec.pass_hz, spec.stop_hz, 19), fs)
        rows = np.array([np.convolve(k, wave) for k in kt])
        step = fs / (8.0 * (2 * delay + 1))
        got = _check(rows, spec, fs, step)
        f_pass, f_stop = _grid(0.0, spec.pass_hz, spec.pass_hz / 16.0), _grid(spec.stop_hz, fs / 2, step)
        amp_p, amp_s = _amplitude(rows, f_pass, fs), np.abs(_amplitude(rows, f_stop, fs))
        want = np.all((amp_p >= 10 ** (-1 / 20)) & (amp_p <= 10 ** (1 / 20)), axis=1)
        want &= np.all(amp_s <= 10 ** (-15 / 20), axis=1)
        if spec.deep_db:
            want &= np.all(amp_s[:, f_stop >= 2.0 * spec.stop_hz] <= 10 ** (-25 / 20), axis=1)
        assert len(f_stop) > 64  # the coarse pass runs
        np.testing.assert_array_equal(got, want)
        decided += want.tolist()
    assert any(decided) and not all(decided)  # feasible and infeasible rows (not vacuous)
