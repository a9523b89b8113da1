"""The points the Prony fit fits and their weights (see :func:`.prony_fit.fit_prony`).

:func:`fit_inputs` takes a ``ComplianceSpectrum`` (group-averaged model through its frequency
moments, its variances and spike factors) or plain arrays; :class:`FitInputs` turns them into
the weighted :class:`FitData` of one weighting ('relative', inverse variance with a model-error
floor, uniform); :func:`model_error_floor` is the Paule-Mandel floor of the adaptive weighting.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:  # pragma: no cover
    from .compliance import ComplianceSpectrum


@dataclass(frozen=True)
class FitData:
    """The points of one fit: group centres, their frequency moments, values and weights."""

    omega: NDArray[np.float64]  # group centres (rad/s)
    moments: NDArray[np.float64]  # central moments of omega, (G, M)
    y: NDArray[np.complex128]
    w_re: NDArray[np.float64]
    w_im: NDArray[np.float64]


@dataclass(frozen=True)
class FitInputs:
    """The spectrum as given to ``fit_prony``, before a weighting is chosen."""

    f: NDArray[np.float64]
    y: NDArray[np.complex128]
    moments: NDArray[np.float64]  # omega moments
    var: NDArray[np.float64] | None  # complex variance per point
    factor: NDArray[np.float64]  # spike down-weighting factor
    w_given: NDArray[np.float64] | None

    def data(self, w: NDArray[np.float64]) -> FitData:
        if not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError("fit weights must be finite and >= 0")
        return FitData(2 * np.pi * self.f, self.moments, self.y, w, w.copy())

    def relative(self) -> FitData:
        w = self.factor / np.maximum(np.abs(self.y) ** 2, 1e-300)
        return self.data(w / np.median(w[w > 0]))

    def floored(self, eps2: float) -> FitData:
        """Weights 2 / (variance + eps^2 |y|^2) per part, times the spike factor."""
        # inverse_variance checks for variances and 'auto' picks adaptive only with them
        assert self.var is not None
        return self.data(self.factor * 2.0 / (self.var + eps2 * np.abs(self.y) ** 2))


def fit_inputs(
    spectrum: ComplianceSpectrum | None,
    freq_Hz: ArrayLike | None,
    value: ArrayLike | None,
    weight: ArrayLike | None,
) -> FitInputs:
    """The points of a ``ComplianceSpectrum`` or of plain arrays (Hz, complex 1/Pa, weights)."""
    var: NDArray[np.float64] | None
    w_iv: NDArray[np.float64] | None
    if spectrum is not None:
        f = np.asarray(spectrum.freq_Hz, dtype=float)
        y = np.asarray(spectrum.value, dtype=complex)
        mom = np.asarray(spectrum.freq_moments_Hz, dtype=float)
        var = np.asarray(spectrum.variance, dtype=float)
        w_iv = np.asarray(spectrum.weight, dtype=float)
        factor = w_iv * var / 2.0  # spike down-weighting factor (1 for normal points)
    else:
        f = np.asarray(freq_Hz, dtype=float)
        y = np.asarray(value, dtype=complex)
        if f.shape != y.shape or f.ndim != 1:
            raise ValueError("freq_Hz and value must be 1-D arrays of equal length")
        if f.size == 0 or np.any(f <= 0) or not np.all(np.isfinite(y)):
            raise ValueError("freq_Hz must be > 0 and value finite")
        mom = np.zeros((f.size, 1))
        mom[:, 0] = 1.0
        w_iv = None if weight is None else np.asarray(weight, dtype=float)
        var = None if w_iv is None else 2.0 / np.maximum(w_iv, 1e-300)
        factor = np.ones(f.size)
    mom = mom * (2 * np.pi) ** np.arange(mom.shape[1])[None, :]
    return FitInputs(f, y, mom, var, factor, w_iv)


def model_error_floor(inp: FitInputs, resid: NDArray[np.complex128], p: int) -> float:
    """Relative model-error variance eps^2 (Paule-Mandel): chi^2(eps) = N - p, eps >= 0.

    chi^2(eps) = sum factor 2 |r|^2 / (variance + eps^2 |y|^2) over the points; eps = 0 when
    the data are already consistent with the model within their noise.
    """
    from scipy.optimize import brentq  # noqa: PLC0415 - scipy.optimize (0.7 s); only fits need it

    a = inp.factor * 2.0 * np.abs(resid) ** 2
    y2 = np.abs(inp.y) ** 2
    target = max(2 * inp.y.size - p, 1)

    def g(log_eps2: float) -> float:
        return float(np.sum(a / (inp.var + np.exp(log_eps2) * y2))) - target

    if g(-80.0) <= 0:
        return 0.0
    hi = 0.0
    while g(hi) > 0 and hi < 20:
        hi += 5.0
    return float(np.exp(brentq(g, -80.0, hi, xtol=1e-6)))
