"""Tracking errors of a measured output against the desired record (paper Table I).

E2 = ||z - z_d||_2 / ||z_d||_2 * 100 and Einf = ||z - z_d||_inf / ||z_d||_inf * 100 (%) on the
whole signals ("whole signal"); because z_d carries the preload these are diluted by the DC
(about 6x for 0.5 nN rms on 3 nN).  The AC-part errors ``e2_ac_percent`` and
``einf_ac_percent`` use the same numerators over the fluctuating part z_d - mean(z_d): they
measure how well the excitation itself is tracked, are the figures comparable with the
paper's Table I (4.69 % / 4.31 % at iteration 5), and are the headline of Table I and the
MIIC learner's default stop metric (:class:`nbvs_ros.core.control.miic.MIICConfig`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["TrackingErrors", "desired_norms", "tracking_errors"]


@dataclass(frozen=True)
class TrackingErrors:
    """Relative tracking errors in percent (Table I definitions, plus AC-referenced ones).

    Attributes
    ----------
    e2_percent : float
        ||z - z_d||_2 / ||z_d||_2 * 100 (whole signal, preload included).
    einf_percent : float
        ||z - z_d||_inf / ||z_d||_inf * 100 (whole signal).
    e2_ac_percent, einf_ac_percent : float
        The same numerators over the norms of z_d - mean(z_d) (AC part: the headline).

    Each is ``inf`` when its denominator is 0.
    """

    e2_percent: float
    einf_percent: float
    e2_ac_percent: float
    einf_ac_percent: float


def desired_norms(z_d: NDArray[np.float64]) -> tuple[float, float, float, float]:
    """Norms of the desired record that the tracking errors divide by.

    Parameters
    ----------
    z_d : ndarray of float64
        Desired output record (output units, e.g. N).

    Returns
    -------
    tuple of float
        (||z_d||_2, ||z_d||_inf, ||z_d - mean||_2, ||z_d - mean||_inf), output units.
    """
    ac = z_d - z_d.mean()
    return (
        float(np.linalg.norm(z_d)),
        float(np.max(np.abs(z_d))),
        float(np.linalg.norm(ac)),
        float(np.max(np.abs(ac))),
    )


def tracking_errors(
    z: ArrayLike, z_d: ArrayLike, _norms: tuple[float, float, float, float] | None = None
) -> TrackingErrors:
    """Tracking errors of the output ``z`` against the desired ``z_d``.

    Parameters
    ----------
    z, z_d : array_like
        Measured and desired records (same units, e.g. N; same shape).
    _norms : tuple of float, optional
        Precomputed :func:`desired_norms` of ``z_d`` (the learner caches them).

    Returns
    -------
    TrackingErrors
        E2 / Einf, whole-signal and AC-referenced (%).

    Raises
    ------
    ValueError
        If the shapes differ.
    """
    z = np.asarray(z, dtype=np.float64)
    z_d = np.asarray(z_d, dtype=np.float64)
    if z.shape != z_d.shape:
        raise ValueError(f"z has shape {z.shape} but z_d has {z_d.shape}; pass matching records")
    d2, dinf, a2, ainf = _norms if _norms is not None else desired_norms(z_d)
    e = z - z_d

    def ratio(num: float, den: float) -> float:
        return 100.0 * num / den if den > 0 else math.inf

    e2 = float(np.linalg.norm(e))
    einf = float(np.max(np.abs(e)))
    return TrackingErrors(
        e2_percent=ratio(e2, d2),
        einf_percent=ratio(einf, dinf),
        e2_ac_percent=ratio(e2, a2),
        einf_ac_percent=ratio(einf, ainf),
    )
