"""AO -> AI latency of a DAQ board from a probe signal and its loopback (cross-correlation).

A DAQ that clocks its AI from the AO sample clock acquires AI sample ``k`` at the same clock
edge that updates AO sample ``k``; the analog path (DAC settling, filters, ADC pipeline) still
delays the signal by a few samples.  That delay is measured on every start-up, never assumed:
a short pseudo-random probe ``x`` is written to AO, the loopback AI ``y`` is read on the same
clock, and the latency is the lag of the largest normalised cross-correlation

.. math::  \\rho(L) = \\frac{\\sum_k \\tilde x_k \\tilde y_{k+L}}
           {\\sqrt{\\sum_k \\tilde x_k^2 \\, \\sum_k \\tilde y_{k+L}^2}},
           \\qquad L = 0 \\dots L_{max}

(tilde: mean removed), so any gain and offset of the loopback drop out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

#: Below this peak correlation the AI channel does not carry the probe (no loopback wired).
MIN_CORRELATION = 0.5


@dataclass(frozen=True)
class Latency:
    """Measured latency: ``samples`` (-1 = no loopback seen) and the peak correlation."""

    samples: int
    correlation: float

    @property
    def measured(self) -> bool:
        return self.samples >= 0


def probe_signal(n: int, amplitude_V: float, tail: int, seed: int = 1) -> NDArray[np.float64]:
    """A seeded random +-``amplitude_V`` binary sequence of ``n`` samples ending in ``tail``
    zeros (the output ends at 0 V and the last lags are still acquired)."""
    if n <= tail + 16:
        raise ValueError(f"probe of {n} samples is too short for a {tail}-sample tail")
    rng = np.random.default_rng(seed)
    x = amplitude_V * np.where(rng.random(n - tail) < 0.5, -1.0, 1.0)
    x[0] = 0.0  # start from the idle 0 V
    return np.concatenate((x, np.zeros(tail)))


def estimate_latency(x: NDArray[np.float64], y: NDArray[np.float64], max_lag: int) -> Latency:
    """The lag ``L`` in ``0..max_lag`` samples maximising rho(L) between AO ``x`` and AI ``y``.

    Parameters
    ----------
    x, y : arrays of equal length (V): the probe written and the loopback read.
    max_lag : the largest lag tried (samples), less than ``len(x) / 2``.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"probe and loopback differ in shape: {x.shape} vs {y.shape}")
    n = x.size
    if not 0 <= max_lag < n // 2:
        raise ValueError(f"max_lag {max_lag} must be in [0, {n // 2})")
    best, best_rho = -1, 0.0
    for lag in range(max_lag + 1):
        a = x[: n - lag] - x[: n - lag].mean()
        b = y[lag:] - y[lag:].mean()
        den = float(np.sqrt(np.dot(a, a) * np.dot(b, b)))
        rho = float(np.dot(a, b)) / den if den > 0 else 0.0
        if rho > best_rho:
            best, best_rho = lag, rho
    if best_rho < MIN_CORRELATION:
        return Latency(-1, best_rho)
    return Latency(best, best_rho)
