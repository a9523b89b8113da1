"""Compose a drive run the way the rig plays it: ramp, cyclic pre-roll, then the record.

A measured waveform (volts, one period of a periodic signal, e.g. an MIIC input) is preceded by

1. a smooth raised-cosine ramp from 0 V to the first pre-roll sample (``ramp_s``, default
   0.1 s), so the piezo never sees a step, and
2. a cyclic pre-roll: the last ``preroll_s`` (default 1 s) of the waveform itself, so that
   hysteresis, z dynamics and the viscoelastic memory (slowest tau 25 ms) are in periodic
   steady state when the record starts.  Both surfaces get the same history, so a replay on
   the hard reference sees exactly the same hysteresis branch.

:func:`ramp_down` is the matching exit: a raised-cosine from the last played value to 0 V
(used after a run and when a run is cancelled).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .rig import Sampling

#: Record timing defaults; the single source is :mod:`nbvs_ros.core.model.rig`.
_SAMPLING = Sampling()


def _check_rate(sample_rate_Hz: float) -> None:
    if not (np.isfinite(sample_rate_Hz) and sample_rate_Hz > 0):
        raise ValueError(f"sample_rate_Hz must be finite and > 0 Hz, got {sample_rate_Hz}")


def _check_duration(name: str, value_s: float) -> None:
    if not (np.isfinite(value_s) and value_s >= 0):
        raise ValueError(f"{name} must be finite and >= 0 s, got {value_s}")


def raised_cosine(start_V: float, end_V: float, n: int) -> NDArray[np.float64]:
    """n samples from start_V (inclusive) towards end_V (exclusive), zero slope at both ends."""
    i = np.arange(n, dtype=float)
    return start_V + (end_V - start_V) * 0.5 * (1.0 - np.cos(np.pi * i / max(n, 1)))


@dataclass(frozen=True, eq=False)
class ComposedRun:
    """A full drive sequence and where the record sits in it.

    ``samples_V``: everything to play (V); ``record``: slice of the waveform proper;
    ``n_ramp`` and ``n_preroll``: sample counts of the lead-in parts.
    """

    samples_V: NDArray[np.float64]
    sample_rate_Hz: float
    n_ramp: int
    n_preroll: int
    n_record: int

    @property
    def record(self) -> slice:
        start = self.n_ramp + self.n_preroll
        return slice(start, start + self.n_record)

    @property
    def record_V(self) -> NDArray[np.float64]:
        return self.samples_V[self.record]

    @property
    def duration_s(self) -> float:
        return self.samples_V.size / self.sample_rate_Hz


def validate_waveform(waveform_V: ArrayLike) -> NDArray[np.float64]:
    """Return the waveform as a contiguous float64 1-D array or raise a ValueError."""
    w = np.ascontiguousarray(waveform_V, dtype=float)
    if w.ndim != 1:
        raise ValueError(
            f"waveform_V must be 1-D (one sample per DAC update), got shape {w.shape}; "
            "flatten it or pass one channel"
        )
    if w.size == 0:
        raise ValueError("waveform_V is empty; pass at least one sample")
    bad = np.nonzero(~np.isfinite(w))[0]
    if bad.size:
        raise ValueError(
            f"waveform_V has {bad.size} non-finite samples (first at index {bad[0]}); "
            "replace NaN/inf before playing"
        )
    return w


def compose_run(
    waveform_V: ArrayLike,
    sample_rate_Hz: float = _SAMPLING.sample_rate_Hz,
    preroll_s: float = 1.0,
    ramp_s: float = 0.1,
) -> ComposedRun:
    """Ramp (0 V -> first pre-roll sample) + cyclic pre-roll (last ``preroll_s``) + waveform.

    ``preroll_s`` must not exceed the waveform's duration; 0 disables the pre-roll (cold
    start).  ``ramp_s`` = 0 disables the ramp (the first sample then jumps from 0 V).
    """
    w = validate_waveform(waveform_V)
    _check_rate(sample_rate_Hz)
    _check_duration("preroll_s", preroll_s)
    _check_duration("ramp_s", ramp_s)
    n_pre = int(round(preroll_s * sample_rate_Hz))
    if n_pre > w.size:
        raise ValueError(
            f"preroll_s = {preroll_s} s ({n_pre} samples) is longer than the waveform "
            f"({w.size} samples = {w.size / sample_rate_Hz} s); use preroll_s <= the waveform "
            "duration"
        )
    n_ramp = int(round(ramp_s * sample_rate_Hz))
    pre = w[w.size - n_pre :] if n_pre else w[:0]
    target = pre[0] if n_pre else w[0]
    ramp = raised_cosine(0.0, float(target), n_ramp)
    samples = np.concatenate([ramp, pre, w])
    return ComposedRun(samples, float(sample_rate_Hz), n_ramp, n_pre, w.size)


def ramp_down(
    last_V: float, sample_rate_Hz: float = _SAMPLING.sample_rate_Hz, ramp_s: float = 0.1
) -> NDArray:
    """Raised-cosine from ``last_V`` (already played) to exactly 0 V at the last sample."""
    if not np.isfinite(last_V):
        raise ValueError(f"last_V must be finite, got {last_V}")
    _check_rate(sample_rate_Hz)
    _check_duration("ramp_s", ramp_s)
    n = max(int(round(ramp_s * sample_rate_Hz)), 1)
    i = np.arange(1, n + 1, dtype=float)
    return last_V * 0.5 * (1.0 + np.cos(np.pi * i / n))
