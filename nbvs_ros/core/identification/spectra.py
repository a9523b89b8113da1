"""Spectral estimates of recorded signals: Welch PSD, H1 frequency response, -3 dB bandwidth.

Arrays in, arrays or dataclasses out; no ROS, no plotting.  Every function works on a
uniformly sampled record x[i] = x(i / fs), fs the sample rate in Hz; frequencies are in Hz.

* :func:`power_spectrum`: one-sided Welch PSD S_xx(f) (unit^2/Hz; Hann window, 50 % overlap,
  segment mean removed), DC bin dropped (paper Fig. 6);
* :func:`frequency_response`: Welch H1 estimate H(f) = S_uy(f) / S_uu(f) of an input ->
  output pair with the magnitude-squared coherence gamma^2 = |S_uy|^2 / (S_uu S_yy), its
  low-frequency gain and its first -3 dB crossing (:func:`minus_3dB_crossing`; Fig. 5, the
  z-axis bandwidth);
* :func:`amplitude_spectrum`: single-sided amplitude 2 |X_k| / n of every rfft bin (Fig. 8);
* :func:`in_band_power_ratio`: error-to-reference power in (0, cutoff] from two PSDs.

The segment length (:func:`welch_nperseg`) is a power of two giving about 3 Hz resolution with
at least 8 segments.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal

__all__ = [
    "FrequencyResponse",
    "amplitude_spectrum",
    "frequency_response",
    "in_band_power_ratio",
    "minus_3dB_crossing",
    "power_spectrum",
    "welch_nperseg",
]


def welch_nperseg(n: int, fs: float, resolution_Hz: float = 3.0) -> int:
    """Welch segment length for a record of ``n`` samples at ``fs`` Hz.

    Parameters
    ----------
    n : int
        Record length (samples).
    fs : float
        Sample rate (Hz).
    resolution_Hz : float, optional
        Target frequency resolution fs / nperseg (Hz), default 3 Hz.

    Returns
    -------
    int
        A power of two near fs / resolution_Hz, at most n / 8 rounded down to a power of two
        (at least 8 segments) and never below 256.
    """
    target = 2 ** int(np.round(np.log2(fs / resolution_Hz)))
    return int(max(256, min(target, 2 ** int(np.log2(max(n // 8, 256))))))


def power_spectrum(
    x: ArrayLike, fs: float, nperseg: int | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One-sided Welch power spectral density without the DC bin.

    Parameters
    ----------
    x : array_like
        Record (any unit u).
    fs : float
        Sample rate (Hz).
    nperseg : int, optional
        Segment length (samples); default :func:`welch_nperseg`.

    Returns
    -------
    freq_Hz : ndarray of float64
        Bin frequencies k fs / nperseg, k >= 1 (Hz).
    psd : ndarray of float64
        S_xx(f) (u^2/Hz; Hann window, 50 % overlap, segment mean removed).
    """
    xa = np.asarray(x, dtype=float)
    nps = nperseg or welch_nperseg(xa.size, fs)
    f, p = signal.welch(xa, fs=fs, nperseg=nps, detrend="constant")
    return f[1:], p[1:]


def in_band_power_ratio(
    freq_Hz: ArrayLike, psd_error: ArrayLike, psd_reference: ArrayLike, cutoff_Hz: float
) -> float:
    """Ratio of the error power to the reference power in the band (0, cutoff_Hz].

    Parameters
    ----------
    freq_Hz : array_like
        Bin frequencies (Hz) shared by both PSDs (e.g. from :func:`power_spectrum`).
    psd_error, psd_reference : array_like
        PSDs (same unit^2/Hz) of the error (e.g. F - z_d) and of the reference (z_d).
    cutoff_Hz : float
        Upper band edge (Hz), inclusive.

    Returns
    -------
    float
        sum_band S_ee / max(sum_band S_dd, 1e-300) (dimensionless; equal bin widths cancel).
    """
    f = np.asarray(freq_Hz, dtype=float)
    pe = np.asarray(psd_error, dtype=float)
    pd = np.asarray(psd_reference, dtype=float)
    band = (f > 0) & (f <= cutoff_Hz)
    return float(np.sum(pe[band]) / max(np.sum(pd[band]), 1e-300))


@dataclass(frozen=True)
class FrequencyResponse:
    """Welch H1 estimate of one input -> output record (Fig. 5).

    Attributes
    ----------
    freq_Hz : ndarray of float64
        Bin frequencies (Hz), DC excluded.
    H : ndarray of complex128
        H1 = S_uy / S_uu (output unit per input unit, e.g. m/V); NaN where S_uu = 0.
    coherence : ndarray of float64
        Magnitude-squared coherence gamma^2 in [0, 1].
    dc_gain : float
        Mean |H| over the lowest bins (output per input unit).
    bandwidth_Hz : float or None
        First frequency where |H| falls below dc_gain / sqrt(2), i.e. -3 dB (linear
        interpolation in dB, :func:`minus_3dB_crossing`); None if it never does.
    nperseg : int
        Welch segment length (samples); the resolution is fs / nperseg.
    """

    freq_Hz: NDArray[np.float64]
    H: NDArray[np.complex128]
    coherence: NDArray[np.float64]
    dc_gain: float
    bandwidth_Hz: float | None
    nperseg: int

    @property
    def magnitude_dB(self) -> NDArray[np.float64]:
        """20 log10 |H| (dB re 1 output unit per input unit)."""
        return 20.0 * np.log10(np.abs(self.H))

    @property
    def phase_deg(self) -> NDArray[np.float64]:
        """Unwrapped phase of H (degrees)."""
        return np.degrees(np.unwrap(np.angle(self.H)))


def minus_3dB_crossing(
    freq_Hz: NDArray[np.float64], magnitude: NDArray[np.float64], reference: float, start: int = 1
) -> float | None:
    """First frequency at or after bin ``start`` where ``magnitude`` drops below -3 dB.

    The first bin k >= start with magnitude[k] < reference / sqrt(2) is found and the crossing
    of the level 20 log10(reference) - 10 log10(2) dB is interpolated linearly in dB between
    bins k - 1 and k.

    Parameters
    ----------
    freq_Hz : ndarray of float64
        Ascending bin frequencies (Hz).
    magnitude : ndarray of float64
        |H| on those bins (any unit, > 0).
    reference : float
        Reference gain (same unit), e.g. the low-frequency gain.
    start : int, optional
        First bin searched, >= 1 (bins before it are the reference band).

    Returns
    -------
    float or None
        The crossing frequency (Hz), None if the magnitude never falls below the level.
    """
    if start < 1:
        raise ValueError(f"start = {start} must be >= 1 (the crossing interpolates from k - 1)")
    below = np.flatnonzero(magnitude[start:] < reference / np.sqrt(2.0))
    if not below.size:
        return None
    k = start + int(below[0])
    thr = 20 * np.log10(reference) - 10 * np.log10(2.0)
    m0, m1 = 20 * np.log10(magnitude[k - 1]), 20 * np.log10(magnitude[k])
    frac = (m0 - thr) / (m0 - m1) if m0 != m1 else 0.0
    return float(freq_Hz[k - 1] + frac * (freq_Hz[k] - freq_Hz[k - 1]))


def frequency_response(
    u: ArrayLike, y: ArrayLike, fs: float, nperseg: int | None = None, dc_band_Hz: float = 20.0
) -> FrequencyResponse:
    """H1 = S_uy / S_uu with Welch averaging (Hann, 50 % overlap, means removed).

    Parameters
    ----------
    u, y : array_like
        Input and output records, 1-D and of equal length (e.g. drive in V, deflection in m).
    fs : float
        Sample rate (Hz).
    nperseg : int, optional
        Welch segment length (samples); default :func:`welch_nperseg`.
    dc_band_Hz : float, optional
        The reference gain is the mean |H| over the bins in (0, dc_band_Hz] (at least 3
        bins); default 20 Hz.  The -3 dB search starts after those bins.

    Returns
    -------
    FrequencyResponse

    Raises
    ------
    ValueError
        If ``u`` and ``y`` are not 1-D of equal length.
    """
    ua = np.asarray(u, dtype=float)
    ya = np.asarray(y, dtype=float)
    if ua.shape != ya.shape or ua.ndim != 1:
        raise ValueError(
            f"input and output must be 1-D of equal length, got {ua.shape}, {ya.shape}"
        )
    nps = nperseg or welch_nperseg(ua.size, fs)
    f, puu = signal.welch(ua, fs=fs, nperseg=nps, detrend="constant")
    _, pyy = signal.welch(ya, fs=fs, nperseg=nps, detrend="constant")
    _, puy = signal.csd(ua, ya, fs=fs, nperseg=nps, detrend="constant")
    f, puu, pyy, puy = f[1:], puu[1:], pyy[1:], puy[1:]
    ok = puu > 0
    H = np.where(ok, puy / np.where(ok, puu, 1.0), np.nan)
    coh = np.where(ok, np.abs(puy) ** 2 / np.maximum(puu * pyy, 1e-300), 0.0)
    n_dc = max(3, int(np.count_nonzero(f <= dc_band_Hz)))
    mag = np.abs(H)
    dc = float(np.nanmean(mag[:n_dc]))
    bw = minus_3dB_crossing(f, mag, dc, n_dc)
    return FrequencyResponse(f, H, coh, dc, bw, nps)


def amplitude_spectrum(x: ArrayLike, fs: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Single-sided amplitude spectrum of the whole record, DC excluded.

    Parameters
    ----------
    x : array_like
        Record of n samples (any unit u).
    fs : float
        Sample rate (Hz).

    Returns
    -------
    freq_Hz : ndarray of float64
        rfft bin frequencies k fs / n, k >= 1 (Hz).
    amplitude : ndarray of float64
        2 |X_k| / n (u): the amplitude of a sinusoid centred on bin k.
    """
    xa = np.asarray(x, dtype=float)
    X = np.fft.rfft(xa)
    # numpy's stubs type rfftfreq as floating[Any]; it returns float64
    f = cast(NDArray[np.float64], np.fft.rfftfreq(xa.size, 1.0 / fs))
    return f[1:], 2.0 * np.abs(X[1:]) / xa.size
