"""Optical-lever sensitivity (InvOLS) from the contact part of a force-distance ramp.

Arrays in, a dataclass out; no ROS.  z in m (increasing = sample raised toward the tip),
photodiode signal in V.

On a rigid reference surface the lever deflects exactly as far as the sample is pushed past
the contact point, so the photodiode signal is

    V(z) = V_free                          (z < z_c, free lever)
    V(z) = V_free + (z - z_c) / C_t        (z >= z_c, in contact),

with C_t the static inverse optical-lever sensitivity (m/V).  :func:`fit_force_curve` finds
the free level from the points before contact, fits a straight line to the contact points
whose rise above the free level lies in a fraction window of the maximal rise (away from the
contact kink and from detector saturation), and returns C_t = 1 / slope with its standard
error and the contact point.

References
----------
J. L. Hutter and J. Bechhoefer, Rev. Sci. Instrum. 64, 1868 (1993) (InvOLS on a hard
surface); H.-J. Butt, B. Cappella and M. Kappl, Surf. Sci. Rep. 59, 1 (2005), sec. 3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...errors import NbvsError

__all__ = ["InvolsFit", "SensitivityFitError", "contact_line", "fit_force_curve"]

_MIN_FIT_POINTS = 4
_MIN_FREE_POINTS = 3
#: the maximal rise must exceed this many noise standard deviations to count as contact
_CONTACT_SNR = 10.0


class SensitivityFitError(NbvsError, ValueError):
    """A force curve cannot give an InvOLS (no contact, too few points, bad input)."""


@dataclass(frozen=True)
class InvolsFit:
    """Straight-line fit of the contact part of a force-distance ramp.

    Attributes
    ----------
    sensitivity_m_per_V, sensitivity_stderr_m_per_V : float
        InvOLS C_t = 1 / slope and its standard error s_slope / slope^2 (m/V).
    slope_V_per_m, slope_stderr_V_per_m : float
        dV/dz of the contact line and its standard error (V/m).
    contact_z_m : float
        z where the contact line meets the free level (m).
    free_level_V : float
        Mean photodiode signal of the free points (V).
    r_squared : float
        Coefficient of determination of the line over the fitted points.
    residual_rms_V : float
        RMS residual of the fitted points (V).
    fitted : ndarray of bool
        Mask of the points used in the line fit.
    n_points : int
        Number of fitted points.
    """

    sensitivity_m_per_V: float
    sensitivity_stderr_m_per_V: float
    slope_V_per_m: float
    slope_stderr_V_per_m: float
    contact_z_m: float
    free_level_V: float
    r_squared: float
    residual_rms_V: float
    fitted: NDArray[np.bool_]
    n_points: int


def _noise_sigma(v: NDArray[np.float64]) -> float:
    """Robust white-noise std from second differences (zero on lines, one outlier per kink).

    d2_i = v_{i+1} - 2 v_i + v_{i-1} has std sqrt(6) sigma for white noise; MAD / 0.6745.
    """
    d2 = np.diff(v, 2)
    return float(np.median(np.abs(d2 - np.median(d2))) / 0.6745 / math.sqrt(6.0))


def _line_fit(
    z: NDArray[np.float64], v: NDArray[np.float64], sem: NDArray[np.float64] | None
) -> tuple[float, float, NDArray[np.float64]]:
    """Least-squares line v = a + b z; returns (a, b, 2x2 covariance of (a, b)).

    Weighted with 1/sem^2 (absolute errors) when sem is given, else unweighted with the
    residual variance s^2 = sum r^2 / (n - 2).
    """
    w = np.ones_like(z) if sem is None else 1.0 / sem**2
    zc = float(np.sum(w * z) / np.sum(w))  # centre z for a well-conditioned 2x2 system
    x = np.column_stack([np.ones_like(z), z - zc])
    xtwx = x.T @ (x * w[:, None])
    coef = np.linalg.solve(xtwx, x.T @ (w * v))
    cov = np.linalg.inv(xtwx)
    if sem is None:
        r = v - x @ coef
        cov = cov * float(np.sum(r * r)) / (z.size - 2)
    b = float(coef[1])
    a = float(coef[0]) - b * zc
    # covariance of (a, b) with a = a_c - b zc
    t = np.array([[1.0, -zc], [0.0, 1.0]])
    return a, b, np.asarray(t @ cov @ t.T, dtype=float)


def _checked_ramp(
    z_m: ArrayLike,
    photodiode_V: ArrayLike,
    sem_V: ArrayLike | None,
    fit_range: tuple[float, float],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None]:
    """z (m), V and their sem (V), refused (``SensitivityFitError``) when malformed."""
    z = np.asarray(z_m, dtype=float)
    v = np.asarray(photodiode_V, dtype=float)
    if z.ndim != 1 or v.ndim != 1 or z.size != v.size:
        raise SensitivityFitError(
            f"z_m ({z.size}) and photodiode_V ({v.size}) must be 1-D arrays of the same length"
        )
    sem: NDArray[np.float64] | None = None
    if sem_V is not None:
        sem = np.asarray(sem_V, dtype=float)
        if sem.shape != z.shape:
            raise SensitivityFitError(
                f"sem_V has shape {sem.shape}, z_m {z.shape}; give one standard error per point"
            )
        if not (np.all(np.isfinite(sem)) and np.all(sem > 0)):
            raise SensitivityFitError("sem_V must be finite and > 0 everywhere (or None)")
    if not (np.all(np.isfinite(z)) and np.all(np.isfinite(v))):
        raise SensitivityFitError("z_m or photodiode_V contains NaN or inf; drop those points")
    lo_f, hi_f = (float(fit_range[0]), float(fit_range[1]))
    if not 0.0 <= lo_f < hi_f <= 1.0:
        raise SensitivityFitError(f"fit_range = {fit_range!r} must satisfy 0 <= lo < hi <= 1")
    if z.size < _MIN_FIT_POINTS + _MIN_FREE_POINTS:
        raise SensitivityFitError(
            f"the ramp has {z.size} points; need at least {_MIN_FIT_POINTS + _MIN_FREE_POINTS}"
        )
    if np.any(np.diff(z) <= 0):
        raise SensitivityFitError(
            "z_m is not strictly increasing; pass the approach part only, sorted toward the tip"
        )
    return z, v, sem


def _free_level_and_rise(v: NDArray[np.float64]) -> tuple[float, float, float]:
    """Noise sigma (V), first free level (V) and maximal rise (V); refuses a ramp with no
    contact (rise within 10 sigma) or a falling signal."""
    sigma = _noise_sigma(v)
    n_head = max(_MIN_FREE_POINTS, v.size // 10)
    free = float(np.median(v[:n_head]))
    rise_max = float(np.max(v)) - free
    fall_max = free - float(np.min(v))
    noise_floor = _CONTACT_SNR * max(sigma, 1e-300)
    if rise_max < noise_floor:
        if fall_max >= noise_floor:
            raise SensitivityFitError(
                "the photodiode signal falls instead of rising in contact; invert its sign"
            )
        raise SensitivityFitError(
            f"the signal rises only {rise_max:.3g} V above the free level (noise {sigma:.3g} V):"
            " no contact; ramp further toward the surface"
        )
    return sigma, free, rise_max


def _contact_window(
    z: NDArray[np.float64],
    v: NDArray[np.float64],
    sem: NDArray[np.float64] | None,
    sigma: float,
    free: float,
    rise_max: float,
    fit_range: tuple[float, float],
) -> tuple[NDArray[np.bool_], float]:
    """The points of the contact line and the free level, iterated to a fixed point (step 3)."""
    lo_f, hi_f = (float(fit_range[0]), float(fit_range[1]))
    sel = (v - free >= lo_f * rise_max) & (v - free <= hi_f * rise_max)
    first = int(np.argmax(v - free >= lo_f * rise_max))
    sel[:first] = False  # free-part noise spikes are not contact
    for _ in range(10):
        if int(np.count_nonzero(sel)) < _MIN_FIT_POINTS:
            raise SensitivityFitError(
                f"only {int(np.count_nonzero(sel))} points in the fit window {fit_range!r} of "
                f"the rise (need {_MIN_FIT_POINTS}); sample the contact part more densely"
            )
        a, b, cov = _line_fit(z[sel], v[sel], None if sem is None else sem[sel])
        if not b > 0:
            raise SensitivityFitError(
                f"the contact line has slope {b:.3g} V/m (<= 0); the ramp does not press the "
                "lever (check the z direction and the signal sign)"
            )
        z_c = (free - a) / b
        free_mask = z < z_c - 3.0 * sigma / b
        if int(np.count_nonzero(free_mask)) < _MIN_FREE_POINTS:
            raise SensitivityFitError(
                f"fewer than {_MIN_FREE_POINTS} free points before contact at z = {z_c:.4g} m;"
                " start the ramp further from the surface"
            )
        free = float(np.mean(v[free_mask]))
        z_c = (free - a) / b
        rise_line = b * (float(z[-1]) - z_c)
        pred = b * (z - z_c)
        new_sel = (pred >= lo_f * rise_line) & (pred <= hi_f * rise_line)
        if np.array_equal(new_sel, sel):
            break
        sel = new_sel
    return sel, free


def fit_force_curve(
    z_m: ArrayLike,
    photodiode_V: ArrayLike,
    sem_V: ArrayLike | None = None,
    fit_range: tuple[float, float] = (0.2, 0.9),
) -> InvolsFit:
    """InvOLS from the contact line of an approach ramp on a rigid surface.

    1. The noise sigma comes from the second differences of V (robust to the kink); the free
       level starts as the median of the first 10 % of the points.
    2. The maximal rise R = max(V) - V_free must exceed 10 sigma (else: no contact).
    3. A first line is fitted to the points with rise in [lo, hi] R (``fit_range``), giving
       z_c = z where the line equals V_free.  Then, iterated to a fixed point: V_free = mean
       of the points with z < z_c - 3 sigma / slope; the line is refitted to the points whose
       *line-predicted* rise slope (z - z_c) lies in [lo, hi] R_line, R_line = slope (z_max -
       z_c) (selecting by z, not by the noisy V, keeps the slope unbiased).
    4. Line V = a + b z by least squares (weights 1/sem^2 if ``sem_V`` is given, absolute
       errors; else unweighted, stderr from the residuals).  C_t = 1/b,
       s(C_t) = s(b) / b^2, z_c = (V_free - a) / b.

    Parameters
    ----------
    z_m : array_like
        Sample (piezo) position (m), strictly increasing toward the tip.
    photodiode_V : array_like
        Photodiode deflection signal (V), rising in contact.
    sem_V : array_like, optional
        Standard error of each V (V), > 0 (e.g. from averaged blocks).
    fit_range : tuple of float, optional
        (lo, hi) fractions of the maximal rise to fit, 0 <= lo < hi <= 1; default (0.2, 0.9).

    Returns
    -------
    InvolsFit

    Raises
    ------
    SensitivityFitError
        Mismatched lengths, NaN/inf, z not strictly increasing, no rise above the noise
        (no contact), a falling signal, no free points before contact, fewer than 4 fitted
        points, a non-positive slope.
    """
    z, v, sem = _checked_ramp(z_m, photodiode_V, sem_V, fit_range)
    sigma, free, rise_max = _free_level_and_rise(v)
    sel, free = _contact_window(z, v, sem, sigma, free, rise_max, fit_range)
    if int(np.count_nonzero(sel)) < _MIN_FIT_POINTS:
        raise SensitivityFitError(
            f"only {int(np.count_nonzero(sel))} points in the fit window {fit_range!r} of the"
            f" rise (need {_MIN_FIT_POINTS}); sample the contact part more densely"
        )
    a, b, cov = _line_fit(z[sel], v[sel], None if sem is None else sem[sel])
    if not b > 0:
        raise SensitivityFitError(f"the contact line has slope {b:.3g} V/m (<= 0)")
    z_c = (free - a) / b
    resid = v[sel] - (a + b * z[sel])
    ss_tot = float(np.sum((v[sel] - np.mean(v[sel])) ** 2))
    r2 = 1.0 - float(np.sum(resid**2)) / ss_tot if ss_tot > 0 else float("nan")
    sb = math.sqrt(max(float(cov[1, 1]), 0.0))
    return InvolsFit(
        sensitivity_m_per_V=1.0 / b,
        sensitivity_stderr_m_per_V=sb / b**2,
        slope_V_per_m=b,
        slope_stderr_V_per_m=sb,
        contact_z_m=float(z_c),
        free_level_V=free,
        r_squared=r2,
        residual_rms_V=float(np.sqrt(np.mean(resid**2))),
        fitted=sel.copy(),
        n_points=int(np.count_nonzero(sel)),
    )


def contact_line(
    z_m: ArrayLike,
    photodiode_V: ArrayLike,
    fitted: ArrayLike,
    slope_V_per_m: float,
    contact_z_m: float,
    sem_V: ArrayLike | None = None,
) -> tuple[float, float]:
    """Intercept and free level of a recorded contact line, from its slope and fitted points.

    A (weighted) least-squares line V = a + b z passes through the weighted centroid of its
    points, so with the fitted slope b known

        a = sum w_i (V_i - b z_i) / sum w_i,   w_i = 1 / sem_i^2 (or 1),

    and the free level, where the line meets z_c, is V_free = a + b z_c (the line of
    :func:`fit_force_curve` is V = V_free + b (z - z_c)).

    Parameters
    ----------
    z_m, photodiode_V : array_like
        The ramp's points (m, V).
    fitted : array_like of bool
        Which points entered the fit.
    slope_V_per_m : float
        Fitted slope b (V/m), finite and > 0.
    contact_z_m : float
        Fitted contact point z_c (m), finite.
    sem_V : array_like, optional
        Standard errors of the points (V), > 0; the fit's weights.  None: unweighted.

    Returns
    -------
    intercept_V : float
        a (V).
    free_level_V : float
        V_free (V).

    Raises
    ------
    SensitivityFitError
        Mismatched lengths, no fitted point, non-finite values, a slope <= 0.
    """
    z = np.asarray(z_m, dtype=float)
    v = np.asarray(photodiode_V, dtype=float)
    sel = np.asarray(fitted, dtype=bool)
    if z.ndim != 1 or z.shape != v.shape or sel.shape != z.shape:
        raise SensitivityFitError(
            f"z_m ({z.size}), photodiode_V ({v.size}) and fitted ({sel.size}) must be 1-D "
            "arrays of the same length"
        )
    if not np.any(sel):
        raise SensitivityFitError("no point is marked fitted: the force curve has no fit")
    if not (math.isfinite(slope_V_per_m) and slope_V_per_m > 0 and math.isfinite(contact_z_m)):
        raise SensitivityFitError(
            f"slope {slope_V_per_m!r} V/m must be finite and > 0 and contact z "
            f"{contact_z_m!r} m finite"
        )
    w = np.ones(int(sel.sum()))
    if sem_V is not None:
        sem = np.asarray(sem_V, dtype=float)
        if sem.shape != z.shape or not np.all(np.isfinite(sem[sel]) & (sem[sel] > 0)):
            raise SensitivityFitError("sem_V must have one finite value > 0 per fitted point")
        w = 1.0 / sem[sel] ** 2
    r = v[sel] - slope_V_per_m * z[sel]
    if not np.all(np.isfinite(r)):
        raise SensitivityFitError("the fitted points contain NaN or inf")
    a = float(np.sum(w * r) / np.sum(w))
    return a, a + slope_V_per_m * float(contact_z_m)
