"""The Welch PSD of a free lever's photodiode record and its statistics (thermal tune, part 1).

:func:`thermal_psd` is the one-sided Hann, 50 %-overlap Welch PSD with its effective number of
averages (:func:`welch_statistics`, which also gives the bin-correlation factor the SHO fit's
covariance needs); :func:`sho_psd` is the SHO model; :func:`find_peak` finds the resonance.
The fit and the spring constant are in :mod:`nbvs_ros.core.calibration.thermal`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage, signal

from ...errors import NbvsError

_DEFAULT_SEGMENT = 2**14
_MIN_SEGMENT = 256


class ThermalFitError(NbvsError, ValueError):
    """A thermal tune cannot be analysed (no resonance, bad input); the message says why."""


def sho_psd(
    f_Hz: ArrayLike, amplitude: float, resonance_Hz: float, quality_factor: float, floor: float
) -> NDArray[np.float64]:
    """SHO thermal PSD plus white floor: A / ((1 - (f/f0)^2)^2 + (f/(f0 Q))^2) + B.

    Parameters
    ----------
    f_Hz : array_like
        Frequencies (Hz).
    amplitude : float
        A, the PSD of the SHO term at f -> 0 (unit^2/Hz).
    resonance_Hz : float
        f0 (Hz).
    quality_factor : float
        Q.
    floor : float
        B (unit^2/Hz).

    Returns
    -------
    ndarray
        S(f) (unit^2/Hz).
    """
    x = np.asarray(f_Hz, dtype=float) / resonance_Hz
    return np.asarray(amplitude / ((1 - x * x) ** 2 + (x / quality_factor) ** 2) + floor)


def welch_statistics(segment_samples: int, n_samples: int) -> tuple[float, float]:
    """Effective averages and bin-correlation factor of a Hann, 50 %-overlap Welch PSD.

    With window w and hop D = M/2, K = 1 + (n - M) // D segments, the periodograms of two
    adjacent segments of Gaussian noise are correlated by
    rho = (sum w[i] w[i + D])^2 / (sum w^2)^2 (1/36 for Hann: the overlap spans only M/2
    samples), so each Welch bin has variance S^2 / n_eff with

        n_eff = K^2 / (K + 2 (K - 1) rho).

    Neighbouring frequency bins are correlated too.  For a statistic that spans many bins of a
    smooth spectrum (a fit), the variance is larger than the independent-bin value by

        c = [G0 + 2 (K - 1)/K G1] / [1 + 2 (K - 1)/K rho],
        G_s = M sum_i w[i]^2 w[i - s]^2 / (sum w^2)^2   (s = 0, D; Parseval over the bins),

    (c -> 2.00 for Hann: G0 = 35/18, G1 = 1/12).

    Parameters
    ----------
    segment_samples : int
        Segment length M.
    n_samples : int
        Record length n >= M.

    Returns
    -------
    n_eff : float
        Effective number of averages per bin.
    correlation_factor : float
        Variance inflation c for fitted parameters.
    """
    m = int(segment_samples)
    hop = m // 2
    k = 1 + (int(n_samples) - m) // hop
    w = signal.get_window("hann", m)
    s2 = float(np.sum(w * w))
    lagged = w[hop:] * w[: m - hop]
    rho = float(np.sum(lagged)) ** 2 / s2**2 if k > 1 else 0.0
    n_eff = k * k / (k + 2 * (k - 1) * rho)
    g0 = m * float(np.sum(w**4)) / s2**2
    g1 = m * float(np.sum(lagged**2)) / s2**2
    frac = (k - 1) / k
    factor = (g0 + 2 * frac * g1) / (1 + 2 * frac * rho)
    return float(n_eff), float(factor)


def _check_record(record_V: ArrayLike, sample_rate_Hz: float) -> NDArray[np.float64]:
    x = np.asarray(record_V, dtype=float)
    if x.ndim != 1:
        raise ThermalFitError(f"record_V has shape {x.shape}; pass a 1-D record of samples")
    if not (math.isfinite(sample_rate_Hz) and sample_rate_Hz > 0):
        raise ThermalFitError(f"sample_rate_Hz = {sample_rate_Hz!r} must be a finite number > 0")
    if x.size < 8 * _MIN_SEGMENT:
        raise ThermalFitError(
            f"record_V has {x.size} samples; a thermal tune needs at least {8 * _MIN_SEGMENT}"
            " (record longer)"
        )
    if not np.all(np.isfinite(x)):
        raise ThermalFitError("record_V contains NaN or inf; record again (check the DAQ range)")
    return x


def _pow2_floor(n: float) -> int:
    return int(2 ** math.floor(math.log2(max(n, 1.0))))


def _auto_segment(x: NDArray[np.float64], fs: float) -> int:
    """Power-of-two segment giving ~1/20 of the peak's FWHM, at least 8 averages."""
    cap = max(_MIN_SEGMENT, _pow2_floor(x.size / 8))
    m = min(4096, cap)
    for attempt in range(2):  # a sharp peak is unresolved at first: measure it again finer
        f, p = signal.welch(x, fs=fs, window="hann", nperseg=m)
        fwhm = _coarse_fwhm(f[1:], p[1:])
        if fwhm is None:
            return min(_DEFAULT_SEGMENT, cap) if attempt == 0 else m
        m_new = int(min(cap, max(_MIN_SEGMENT, 2 ** math.ceil(math.log2(20.0 * fs / fwhm)))))
        if m_new <= m:
            return m_new
        m = m_new
    return m


def _coarse_fwhm(f: NDArray[np.float64], p: NDArray[np.float64]) -> float | None:
    peak = find_peak(f, p)
    if peak is None:
        return None
    i, floor = peak
    half = floor + 0.5 * (p[i] - floor)
    lo = i
    while lo > 0 and p[lo] > half:
        lo -= 1
    hi = i
    while hi < p.size - 1 and p[hi] > half:
        hi += 1
    df = float(f[1] - f[0])
    return max(float(f[hi] - f[lo]), df)


def find_peak(
    f: NDArray[np.float64], p: NDArray[np.float64], min_ratio: float = 3.0
) -> tuple[int, float] | None:
    """Index of the highest peak of a lightly smoothed PSD standing > min_ratio above floor.

    The floor is the median of the PSD (most of a thermal tune's bins are off resonance).
    Returns (index, floor) or None.
    """
    if p.size < 8:
        return None
    width = max(1, p.size // 400) | 1
    smooth = ndimage.uniform_filter1d(p, size=width, mode="nearest")
    floor = float(np.median(smooth))
    # ignore the lowest 1 % of the band: 1/f drift and the detrended DC bin are no resonance
    start = max(1, p.size // 100)
    i = start + int(np.argmax(smooth[start:]))
    if not smooth[i] > min_ratio * floor:
        return None
    return i, floor


def thermal_psd(
    record_V: ArrayLike, sample_rate_Hz: float, segment_samples: int | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """One-sided Welch PSD of a thermal-tune record and its effective number of averages.

    S(f) = scipy.signal.welch(x, fs, window="hann", nperseg=M, noverlap=M/2) (segment mean
    removed), normalised so that sum S df = variance.  Each bin is distributed as
    S(f) chi^2_{2 n_eff} / (2 n_eff) with n_eff from :func:`welch_statistics`.

    Parameters
    ----------
    record_V : array_like
        Photodiode record (V), uniformly sampled.
    sample_rate_Hz : float
        Sample rate fs (Hz).
    segment_samples : int, optional
        Segment length M.  Default: a power of two whose resolution fs / M is about 1/20 of
        the resonance's FWHM (read from a coarse PSD), with at least 8 segments; 2^14 (capped
        at n / 8) when no peak stands out.

    Returns
    -------
    f_Hz : ndarray
        Frequencies (Hz), DC bin dropped.
    psd_V2_per_Hz : ndarray
        One-sided PSD (V^2/Hz).
    n_averages : float
        Effective number of averages n_eff per bin.

    Raises
    ------
    ThermalFitError
        Non-1-D, non-finite or too short a record; a segment longer than the record.
    """
    x = _check_record(record_V, sample_rate_Hz)
    if segment_samples is None:
        m = _auto_segment(x, sample_rate_Hz)
    else:
        m = int(segment_samples)
        if m < 16 or m > x.size:
            raise ThermalFitError(
                f"segment_samples = {segment_samples!r} must be in 16..{x.size} (record length)"
            )
    f, p = signal.welch(
        x, fs=sample_rate_Hz, window="hann", nperseg=m, noverlap=m // 2, detrend="constant"
    )
    n_eff, _ = welch_statistics(m, x.size)
    return np.asarray(f[1:], dtype=float), np.asarray(p[1:], dtype=float), n_eff
