"""Exact synthetic records for tests and benchmarks: periodic Lee-Radok steady state.

Independent of the estimator: the indentation comes from the frequency-domain form of the
Lee-Radok law in periodic steady state, h^m = C * irfft(jwJ(jw) * rfft(P)) with the DC
bin = J0 (Eq. 8-11), not from the time-stepping plant or the spectrum estimator.  For a
periodic band-limited P the convolution h^m = C int J(t-s) dP(s) is exact in the frequency
domain (numpy's e^{-jwt} kernel): FFT[h^m] = C (J0 + sum_i J_i jw tau_i / (1 + jw tau_i)) FFT[P].
(m, C) are the indenter's (:mod:`.indenter`): m = 3/2 and C = C1 for the paper's spherical
tip, m = 2 for a cone, m = 1 for a flat punch.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..model.indenter import Indenter
from ..model.prony import PronySeries
from ..model.rig import TABLE_II_AVERAGE, Sampling, Tip, as_indenter

#: Record timing defaults; the single source is :mod:`nbvs_ros.core.model.rig`.
_SAMPLING = Sampling()


def periodic_indentation_m(
    force_N: NDArray[np.float64],
    sample_rate_Hz: float,
    series: PronySeries = TABLE_II_AVERAGE,
    tip: Indenter | Tip | None = None,
) -> NDArray[np.float64]:
    """Absolute indentation h (m) of a periodic force record P (N), Lee-Radok steady state.

    ``tip``: the indenter (default the paper's spherical tip); h = (C irfft(...))^(1/m).
    """
    ind = as_indenter(tip)
    p = np.asarray(force_N, dtype=float)
    f = np.fft.rfftfreq(p.size, 1.0 / sample_rate_Hz)
    H = series.scaled_complex(2 * np.pi * f)
    H[0] = series.J0_per_Pa
    hm = ind.constant * np.fft.irfft(H * np.fft.rfft(p), p.size)
    return hm ** (1.0 / ind.exponent)


def synthetic_record(
    series: PronySeries = TABLE_II_AVERAGE,
    *,
    fs: float = _SAMPLING.sample_rate_Hz,
    duration_s: float = _SAMPLING.duration_s,
    cutoff_Hz: float = _SAMPLING.cutoff_Hz,
    preload_N: float = 3e-9,
    rms_N: float = 0.5e-9,
    tip: Indenter | Tip | None = None,
    seed: int = 0,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(P, h): a Gaussian band-limited periodic force (N) and its exact indentation (m).

    ``tip`` is the indenter (:class:`~nbvs_ros.core.model.indenter.Indenter`; default the paper's
    spherical tip).
    """
    n = int(round(fs * duration_s))
    f = np.fft.rfftfreq(n, 1.0 / fs)
    rng = np.random.default_rng(seed)
    band = (f > 0) & (f <= cutoff_Hz)
    X = np.zeros(f.size, complex)
    X[band] = rng.normal(size=band.sum()) + 1j * rng.normal(size=band.sum())
    p = np.fft.irfft(X, n)
    p = p * rms_N / p.std() + preload_N
    return p, periodic_indentation_m(p, fs, series, tip)
