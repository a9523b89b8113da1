"""Spectral estimates against known truths: H1 of a known filter, -3 dB crossing, PSD, rfft."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from nbvs_ros.core.identification.spectra import (
    amplitude_spectrum,
    frequency_response,
    in_band_power_ratio,
    minus_3dB_crossing,
    power_spectrum,
    welch_nperseg,
)


def test_frequency_response_of_known_filter() -> None:
    fs, fc = 50_000.0, 1_000.0
    rng = np.random.default_rng(0)
    u = rng.standard_normal(200_000)
    b, a = signal.butter(2, fc, fs=fs)
    y = 3e-9 * signal.lfilter(b, a, u)
    fr = frequency_response(u, y, fs)
    assert fr.dc_gain == pytest.approx(3e-9, rel=0.01)
    assert fr.bandwidth_Hz == pytest.approx(fc, rel=0.02)
    assert np.median(fr.coherence[fr.freq_Hz < 5e3]) > 0.99
    with pytest.raises(ValueError):
        frequency_response(u, y[:-1], fs)


def test_minus_3dB_crossing_interpolates_in_dB() -> None:
    f = np.array([10.0, 20.0, 30.0, 40.0, 50.0])
    ref = 2.0
    mag_dB = np.array([0.0, -4.0, 0.0, -1.0, -5.0])  # re ref
    mag = ref * 10 ** (mag_dB / 20)
    thr_dB = -10 * np.log10(2.0)  # -3.0103 dB
    # first crossing between 10 Hz (0 dB) and 20 Hz (-4 dB), linear in dB
    assert minus_3dB_crossing(f, mag, ref) == pytest.approx(10.0 + 10.0 * -thr_dB / 4.0)
    # bins before ``start`` are not searched: next crossing between 40 Hz and 50 Hz
    assert minus_3dB_crossing(f, mag, ref, start=3) == pytest.approx(
        40.0 + 10.0 * (-1.0 - thr_dB) / 4.0
    )
    assert minus_3dB_crossing(f, np.full(5, ref), ref) is None
    with pytest.raises(ValueError, match="start = 0"):
        minus_3dB_crossing(f, mag, ref, start=0)


def test_welch_nperseg() -> None:
    assert welch_nperseg(300_000, 50_000.0) == 16_384  # 3.05 Hz resolution
    assert welch_nperseg(50_000, 50_000.0) == 4_096  # at least 8 segments
    assert welch_nperseg(100, 50_000.0) == 256


def test_power_spectrum_integrates_to_the_variance() -> None:
    fs = 10_000.0
    rng = np.random.default_rng(3)
    x = 2.0 + 0.5 * rng.standard_normal(200_000)
    f, p = power_spectrum(x, fs)
    assert f[0] == pytest.approx(fs / welch_nperseg(x.size, fs))
    assert np.sum(p) * (f[1] - f[0]) == pytest.approx(0.25, rel=0.02)  # mean removed


def test_amplitude_spectrum_of_a_bin_centred_sinusoid() -> None:
    fs, n = 1_000.0, 1_000
    t = np.arange(n) / fs
    f, A = amplitude_spectrum(1e-9 + 3e-9 * np.sin(2 * np.pi * 50.0 * t), fs)
    assert f[0] == pytest.approx(1.0) and f[-1] == pytest.approx(500.0)
    assert A[49] == pytest.approx(3e-9, rel=1e-9)
    assert np.delete(A, 49).max() < 1e-20


def test_in_band_power_ratio() -> None:
    f = np.array([100.0, 200.0, 300.0, 400.0])
    pe = np.array([1.0, 1.0, 5.0, 100.0])
    pd = np.array([10.0, 10.0, 10.0, 1.0])
    assert in_band_power_ratio(f, pe, pd, 300.0) == pytest.approx(7.0 / 30.0)
    assert in_band_power_ratio(f, pe, np.zeros(4), 300.0) == pytest.approx(7.0 / 1e-300)
