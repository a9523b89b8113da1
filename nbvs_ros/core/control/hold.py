"""Static hold on the soft sample: the staircase that gives MIIC its initial gain (Eq. 1, k = 0).

A rig does not know which piezo voltage puts the tip at the preload force.  The hold plays a
slow staircase of drive levels (V), averages the measured force on the settled second half of
every step, and fits z = g (u - u_c) (:func:`hold_fit`) on the steps whose
force lies around the desired preload: g is the local static gain (N/V) and u_c the voltage
at which the linearised force would vanish.  u_0 = u_c + z_d / g.

:func:`evaluate_hold` tells three outcomes apart (:class:`HoldError` ``kind``):

* ``"no_contact"``: the step-mean force never rises above the first step's by more than the
  noise (or 1 % of the preload): the tip is not in contact;
* ``"too_soft"``: the force rises but stays below the preload at the highest level: the
  sample is softer than the hold range allows (raise ``hold_max_v`` or lower the preload);
* otherwise the gain is fitted around the preload.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...errors import NbvsError
from ..model.rig import Sampling

__all__ = [
    "HoldError",
    "HoldPlan",
    "HoldResult",
    "evaluate_hold",
    "hold_fit",
    "hold_plan",
    "static_gain_from_hold",
]

#: Record timing defaults; the single source is :mod:`nbvs_ros.core.model.rig`.
_SAMPLING = Sampling()

#: A hold force "rises" when max(step means) - first step mean exceeds this many standard
#: errors of a difference of two step means ...
RISE_NOISE_FACTOR = 10.0
#: ... and this fraction of the preload (so drift of a few pN is not called contact).
RISE_MIN_FRACTION = 0.01


class HoldError(NbvsError, ValueError):
    """The static hold cannot give a gain at the preload; ``kind`` says why.

    kind: ``"no_contact"`` (the force did not rise: the tip is not in contact) or
    ``"too_soft"`` (the force rose but stayed below the preload at the highest level).
    """

    def __init__(self, message: str, kind: str) -> None:
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class HoldPlan:
    """A staircase of ``levels_V`` each held ``step_samples`` samples."""

    levels_V: NDArray[np.float64]
    step_samples: int

    @property
    def waveform_V(self) -> NDArray[np.float64]:
        return np.repeat(self.levels_V, self.step_samples)


@dataclass(frozen=True)
class HoldResult:
    """Outcome of a hold: gain (N/V), linearised contact offset (V) and the step means."""

    static_gain_N_per_V: float
    contact_offset_V: float
    levels_V: NDArray[np.float64]
    mean_force_N: NDArray[np.float64]
    used: NDArray[np.bool_]


def hold_fit(u_levels_V: ArrayLike, z_levels: ArrayLike) -> tuple[float, float]:
    """Least-squares line z = gain (u - contact_offset_V) through a short multi-level hold.

    Parameters
    ----------
    u_levels_V : array_like
        Held drive levels (V).
    z_levels : array_like
        Measured outputs (e.g. force, N): either one mean per level or per-sample arrays
        matching ``u_levels_V``.

    Returns
    -------
    gain : float
        Static gain, output units per volt (N/V for force).
    contact_offset_V : float
        Drive (V) at which the fitted line crosses z = 0.

    Raises
    ------
    ValueError
        On mismatched or non-finite input, fewer than 2 distinct levels, or a zero gain.
    """
    u = np.asarray(u_levels_V, dtype=np.float64).ravel()
    z = np.asarray(z_levels, dtype=np.float64).ravel()
    if u.shape != z.shape:
        raise ValueError(
            f"u_levels_V has {u.size} values but z_levels has {z.size}; pass matching arrays"
        )
    if not (np.isfinite(u).all() and np.isfinite(z).all()):
        raise ValueError("u_levels_V / z_levels contain non-finite values; drop those samples")
    if np.unique(u).size < 2:
        raise ValueError(
            f"u_levels_V holds {np.unique(u).size} distinct level(s); a static gain needs at "
            "least 2 different drive levels"
        )
    du = u - u.mean()
    gain = float(np.dot(du, z - z.mean()) / np.dot(du, du))
    if gain == 0.0 or not math.isfinite(gain):
        raise ValueError(
            f"static gain = {gain:g} per V from the hold; the output did not respond to the "
            "drive (no contact?), check the approach before learning"
        )
    offset_V = float(u.mean() - z.mean() / gain)
    return gain, offset_V


def static_gain_from_hold(u_levels_V: ArrayLike, z_levels: ArrayLike) -> float:
    """Static gain from a short two-level (or more) hold: the least-squares slope of z on u.

    Parameters
    ----------
    u_levels_V, z_levels : array_like
        As in :func:`hold_fit` (V; output units, e.g. N).

    Returns
    -------
    float
        Gain in output units per volt (N/V for force); :func:`hold_fit` also gives the
        contact offset.
    """
    return hold_fit(u_levels_V, z_levels)[0]


def hold_plan(
    max_V: float = 40.0,
    n_levels: int = 21,
    step_s: float = 0.1,
    sample_rate_Hz: float = _SAMPLING.sample_rate_Hz,
) -> HoldPlan:
    """Evenly spaced levels 0..``max_V`` (V), each held ``step_s`` (s)."""
    if not max_V > 0:
        raise ValueError(f"hold max_V = {max_V} V must be > 0")
    if n_levels < 3:
        raise ValueError(f"hold n_levels = {n_levels} must be >= 3")
    n = int(round(step_s * sample_rate_Hz))
    if n < 10:
        raise ValueError(f"hold step_s = {step_s} s gives {n} samples per step; use >= 10")
    return HoldPlan(np.linspace(0.0, max_V, n_levels), n)


def evaluate_hold(plan: HoldPlan, force_N: ArrayLike, preload_N: float) -> HoldResult:
    """Fit the static gain around ``preload_N`` from the force measured during ``plan``.

    Uses the steps whose mean force is within [0.5, 2] x preload (at least the two nearest
    to the preload), so the gain is the local slope at the operating point.

    Parameters
    ----------
    plan : HoldPlan
        The staircase that was played (V).
    force_N : array_like
        Measured force of the whole staircase (N), ``plan.waveform_V``'s length.
    preload_N : float
        The desired preload, mean of z_d (N, > 0).

    Returns
    -------
    HoldResult
        Gain (N/V), contact offset (V) and the settled step means.

    Raises
    ------
    HoldError
        ``kind = "no_contact"`` when the step means never rise above the first one by more
        than ``RISE_NOISE_FACTOR`` standard errors and ``RISE_MIN_FRACTION`` x preload;
        ``kind = "too_soft"`` when they rise but stay at or below the preload up to the last
        level (message: raise hold_max_v or lower the preload).
    ValueError
        On a record of the wrong length or a non-positive preload.
    """
    f = np.asarray(force_N, dtype=float)
    n = plan.step_samples
    if f.size != plan.levels_V.size * n:
        raise ValueError(
            f"hold force has {f.size} samples, the plan played "
            f"{plan.levels_V.size * n}; pass the record of this plan"
        )
    if not preload_N > 0:
        raise ValueError(
            f"preload = {preload_N:g} N (mean of the desired force) must be > 0 for a hold"
        )
    steps = f.reshape(plan.levels_V.size, n)[:, n // 2 :]
    means = steps.mean(axis=1)
    if not means.max() > preload_N:
        _raise_short_of_preload(plan.levels_V, steps, means, preload_N)
    used = (means >= 0.5 * preload_N) & (means <= 2.0 * preload_N)
    if used.sum() < 2:
        order = np.argsort(np.abs(means - preload_N))[:2]
        used = np.zeros_like(used)
        used[order] = True
    gain, offset = hold_fit(plan.levels_V[used], means[used])
    return HoldResult(gain, offset, plan.levels_V, means, used)


def _raise_short_of_preload(
    levels_V: NDArray[np.float64],
    steps: NDArray[np.float64],
    means: NDArray[np.float64],
    preload_N: float,
) -> None:
    """The hold stayed below the preload: raise the "no_contact" or the "too_soft" HoldError."""
    max_V = float(levels_V[-1])
    top = int(np.argmax(means))
    rise = float(means[top] - means[0])
    # standard error of a difference of two step means, from the scatter within the steps
    sem2 = steps.var(axis=1, ddof=1) / steps.shape[1]
    noise = float(np.sqrt(2.0 * np.median(sem2)))
    threshold = max(RISE_NOISE_FACTOR * noise, RISE_MIN_FRACTION * preload_N)
    if not rise > threshold:
        raise HoldError(
            f"the hold force did not rise over 0..{max_V:g} V (highest step mean - first = "
            f"{rise:.3g} N; a rise needs > {threshold:.3g} N) and never reached the preload "
            f"{preload_N:.3g} N: the tip is not in contact; approach the sample (or raise "
            f"hold_max_v, now {max_V:g} V, if the surface is beyond the hold range)",
            "no_contact",
        )
    hint = ""
    if top == means.size - 1 and means.size >= 2:
        slope = (means[-1] - means[-2]) / (levels_V[-1] - levels_V[-2])
        if slope > 0:  # linear extrapolation of the last two steps (the Hertz force is convex)
            need_V = max_V + (preload_N - means[-1]) / slope
            hint = f"; about {need_V:.3g} V by a linear extrapolation of the last two steps"
    raise HoldError(
        f"sample softer than the hold range allows: raise hold_max_v (now {max_V:g} V) or "
        f"lower the preload; the force rose to {means[top]:.3g} N at {levels_V[top]:g} V but "
        f"not to the preload {preload_N:.3g} N{hint}",
        "too_soft",
    )
