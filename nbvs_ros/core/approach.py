"""Static hold on the soft sample: the staircase that gives MIIC its initial gain (Eq. 1, k = 0).

A rig does not know which piezo voltage puts the tip at the preload force.  The hold plays a
slow staircase of drive levels (V), averages the measured force on the settled second half of
every step, and fits z = g (u - u_c) (:func:`hold_fit`) on the steps whose
force lies around the desired preload: g is the local static gain (N/V) and u_c the voltage
at which the linearised force would vanish.  u_0 = u_c + z_d / g.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .rig import Sampling

__all__ = [
    "HoldPlan",
    "HoldResult",
    "evaluate_hold",
    "hold_fit",
    "hold_plan",
    "static_gain_from_hold",
]

#: Record timing defaults; the single source is :mod:`nbvs_ros.core.rig`.
_SAMPLING = Sampling()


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
    """
    f = np.asarray(force_N, dtype=float)
    n = plan.step_samples
    if f.size != plan.levels_V.size * n:
        raise ValueError(
            f"hold force has {f.size} samples, the plan played "
            f"{plan.levels_V.size * n}; pass the record of this plan"
        )
    steps = f.reshape(plan.levels_V.size, n)[:, n // 2 :]
    means = steps.mean(axis=1)
    if not means.max() > preload_N:
        raise ValueError(
            f"the hold never reached the preload {preload_N:g} N (max {means.max():g} N at "
            f"{plan.levels_V[-1]:g} V): the tip is not in contact; approach the sample or "
            "raise the hold's max voltage"
        )
    used = (means >= 0.5 * preload_N) & (means <= 2.0 * preload_N)
    if used.sum() < 2:
        order = np.argsort(np.abs(means - preload_N))[:2]
        used = np.zeros_like(used)
        used[order] = True
    gain, offset = hold_fit(plan.levels_V[used], means[used])
    return HoldResult(gain, offset, plan.levels_V, means, used)
