"""Thermal-tune calibration: Welch PSD of a free lever's photodiode signal, SHO fit, K.

Arrays in, dataclasses out; no ROS.  Frequencies in Hz, PSDs one-sided in V^2/Hz.

* :func:`thermal_psd` (in :mod:`.welch`): one-sided Welch PSD (Hann, 50 % overlap) and its
  effective number of averages n_eff (each bin is ~ S(f) chi^2_{2 n_eff} / (2 n_eff), relative
  std 1/sqrt(n_eff));
* :func:`fit_sho`: maximum-likelihood fit of

      S(f) = A / ((1 - (f/f0)^2)^2 + (f / (f0 Q))^2) + B

  to the PSD in a band around the resonance.  The Gamma likelihood of the Welch bins is
  maximised by Fisher scoring, i.e. least squares iteratively weighted by the *model*
  variance S(f)^2 / n_eff (weighting by the data would bias the fit low).  The covariance is
  the inverse Fisher matrix times the window's bin-correlation factor (adjacent Hann bins are
  correlated, so independent-bin statistics would understate the errors by a factor ~1.4).
  The thermal mean square of the resonance is the exact area of the SHO term,

      <V^2> = integral_0^inf A / (...) df = A pi f0 Q / 2;

* :func:`spring_constant`: K = beta k_B T / (C_t^2 <V^2>) (Hutter & Bechhoefer 1993 with the
  Butt-Jaschke factor beta = 0.8174 for mode 1 read through a static InvOLS C_t).

References
----------
J. L. Hutter and J. Bechhoefer, Rev. Sci. Instrum. 64, 1868 (1993).
H.-J. Butt and M. Jaschke, Nanotechnology 6, 1 (1995).
P. D. Welch, IEEE Trans. Audio Electroacoust. 15, 70 (1967) (variance of overlapped averages).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from ..model.rig import ROOM_TEMPERATURE_K
from ..physics.cantilever import BOLTZMANN_J_PER_K, optical_lever_factor
from .welch import ThermalFitError, find_peak, sho_psd, thermal_psd, welch_statistics

__all__ = [
    "SpringConstant",
    "ThermalFit",
    "ThermalFitError",
    "fit_sho",
    "sho_psd",
    "spring_constant",
    "thermal_psd",
    "welch_statistics",
]


@dataclass(frozen=True)
class ThermalFit:
    """SHO fit of a thermal-tune PSD (see :func:`fit_sho`).

    Attributes
    ----------
    resonance_Hz, resonance_stderr_Hz : float
        f0 and its standard error (Hz).
    quality_factor, quality_factor_stderr : float
        Q and its standard error.
    amplitude_V2_per_Hz : float
        A, the SHO term's low-frequency PSD (V^2/Hz).
    floor_V2_per_Hz : float
        White floor B (V^2/Hz).
    mean_square_V2, mean_square_stderr_V2 : float
        <V^2> = A pi f0 Q / 2 of the resonance (floor excluded) and its standard error (V^2).
    band_Hz : tuple of float
        Fitted band (Hz).
    reduced_chi2 : float
        sum ((S_k - S(f_k)) / (S(f_k) / sqrt(n_eff)))^2 / (n_bins - 4); ~1 for a good fit.
    n_bins : int
        Number of fitted PSD bins.
    covariance : ndarray, shape (4, 4)
        Covariance of (A, f0, Q, B), bin correlation included.
    n_averages : float
        n_eff used for the weights.
    """

    resonance_Hz: float
    resonance_stderr_Hz: float
    quality_factor: float
    quality_factor_stderr: float
    amplitude_V2_per_Hz: float
    floor_V2_per_Hz: float
    mean_square_V2: float
    mean_square_stderr_V2: float
    band_Hz: tuple[float, float]
    reduced_chi2: float
    n_bins: int
    covariance: NDArray[np.float64] = field(
        default_factory=lambda: np.full((4, 4), np.nan), compare=False, repr=False
    )
    n_averages: float = float("nan")


def _model_and_jacobian(
    f: NDArray[np.float64], theta: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    a, f0, q, b = theta
    x = f / f0
    d = (1 - x * x) ** 2 + (x / q) ** 2
    s = a / d + b
    # dd/df0 = dd/dx * dx/df0, dx/df0 = -x / f0
    dd_dx = -4 * x * (1 - x * x) + 2 * x / q**2
    jac = np.empty((f.size, 4))
    jac[:, 0] = 1 / d
    jac[:, 1] = -a / d**2 * dd_dx * (-x / f0)
    jac[:, 2] = -a / d**2 * (-2 * x * x / q**3)
    jac[:, 3] = 1.0
    return s, jac


def _nll(p: NDArray[np.float64], s: NDArray[np.float64]) -> float:
    return float(np.sum(p / s + np.log(s)))


def _initial_guess(
    f: NDArray[np.float64], p: NDArray[np.float64], i_peak: int
) -> NDArray[np.float64]:
    width = max(1, p.size // 200) | 1
    smooth = ndimage.uniform_filter1d(p, size=width, mode="nearest")
    edge = max(3, p.size // 20)
    floor = float(min(np.median(smooth[:edge]), np.median(smooth[-edge:])))
    floor = max(floor, 0.0)
    i = i_peak
    height = float(smooth[i] - floor)
    half = floor + 0.5 * height
    lo, hi = i, i
    while lo > 0 and smooth[lo] > half:
        lo -= 1
    while hi < p.size - 1 and smooth[hi] > half:
        hi += 1
    f0 = float(f[i])
    fwhm = max(float(f[hi] - f[lo]), 2 * float(f[1] - f[0]))
    q = max(f0 / fwhm, 0.6)
    a = height / q**2
    return np.array([a, f0, q, floor])


def fit_sho(
    f_Hz: ArrayLike,
    psd_V2_per_Hz: ArrayLike,
    n_averages: float,
    band_Hz: tuple[float, float] | None = None,
) -> ThermalFit:
    """Maximum-likelihood SHO + floor fit of a Welch PSD around the first resonance.

    Model S(f) = A / ((1 - (f/f0)^2)^2 + (f / (f0 Q))^2) + B.  Each Welch bin P_k is
    S(f_k) Gamma(n_eff, 1/n_eff); the negative log-likelihood sum (P_k / S_k + ln S_k) is
    minimised by Fisher scoring (Gauss-Newton with weights n_eff / S_k^2 from the current
    model, step halving), whose fixed point is the maximum-likelihood estimate.  The
    covariance is c (J^T W J)^-1 with c the Hann bin-correlation factor of
    :func:`welch_statistics`.  <V^2> = A pi f0 Q / 2 with its standard error propagated from
    the (A, f0, Q) covariance.

    Parameters
    ----------
    f_Hz : array_like
        PSD frequencies (Hz), increasing, uniformly spaced (as from :func:`thermal_psd`).
    psd_V2_per_Hz : array_like
        One-sided Welch PSD (V^2/Hz).
    n_averages : float
        Effective number of averages n_eff of each bin.
    band_Hz : tuple of float, optional
        (f_lo, f_hi) to fit (Hz).  Default: [f_peak / 3, min(3 f_peak, 0.8 f_max)] around the
        highest peak of the smoothed PSD standing > 3x above its median floor.

    Returns
    -------
    ThermalFit

    Raises
    ------
    ThermalFitError
        No resonance stands above the floor (white noise only, tip in contact), the peak or
        the fitted f0 sits at the band edge, too few bins, a fit that does not converge, bad
        input.
    """
    f, p = _checked_psd(f_Hz, psd_V2_per_Hz, n_averages)
    band, fb, pb, i_peak = _fit_band(f, p, band_Hz)
    theta, s, jac = _fisher_scoring(fb, pb, _initial_guess(fb, pb, i_peak))
    return _thermal_fit(f, fb, pb, band, theta, s, jac, float(n_averages))


def _checked_psd(
    f_Hz: ArrayLike, psd_V2_per_Hz: ArrayLike, n_averages: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The PSD's positive-frequency bins, refused (``ThermalFitError``) when malformed."""
    f = np.asarray(f_Hz, dtype=float)
    p = np.asarray(psd_V2_per_Hz, dtype=float)
    if f.ndim != 1 or f.shape != p.shape:
        raise ThermalFitError(
            f"f_Hz {f.shape} and psd_V2_per_Hz {p.shape} must be 1-D arrays of the same length"
        )
    if not (np.all(np.isfinite(f)) and np.all(np.isfinite(p))):
        raise ThermalFitError("f_Hz or psd_V2_per_Hz contains NaN or inf; recompute the PSD")
    if f.size < 16 or np.any(np.diff(f) <= 0) or np.any(p < 0):
        raise ThermalFitError(
            "the PSD must have >= 16 bins, increasing frequencies and no negative values"
        )
    if not (math.isfinite(n_averages) and n_averages >= 1):
        raise ThermalFitError(f"n_averages = {n_averages!r} must be >= 1 (from thermal_psd)")
    positive = f > 0
    return f[positive], p[positive]


def _fit_band(
    f: NDArray[np.float64], p: NDArray[np.float64], band_Hz: tuple[float, float] | None
) -> tuple[tuple[float, float], NDArray[np.float64], NDArray[np.float64], int]:
    """The band (given, or around the highest peak), its bins and the peak's index in them."""
    if band_Hz is None:
        peak = find_peak(f, p)
        if peak is None:
            raise ThermalFitError(
                "no resonance peak stands 3x above the PSD floor: the lever is not free "
                "(tip in contact?) or the record is detector noise only"
            )
        fp = float(f[peak[0]])
        band = (fp / 3.0, min(3.0 * fp, 0.8 * float(f[-1])))
    else:
        band = (float(band_Hz[0]), float(band_Hz[1]))
        if not (math.isfinite(band[0]) and math.isfinite(band[1]) and 0 <= band[0] < band[1]):
            raise ThermalFitError(f"band_Hz = {band_Hz!r} must be (f_lo, f_hi) with 0 <= lo < hi")
    sel = (f >= band[0]) & (f <= band[1])
    fb, pb = f[sel], p[sel]
    if fb.size < 16:
        raise ThermalFitError(
            f"band {band[0]:.4g}..{band[1]:.4g} Hz holds {fb.size} PSD bins (< 16); widen the "
            "band or use longer segments"
        )
    peak_b = find_peak(fb, pb, min_ratio=3.0 if band_Hz is None else 1.5)
    if peak_b is None:
        raise ThermalFitError(
            f"no resonance peak stands 3x above the floor in {band[0]:.4g}..{band[1]:.4g} Hz; "
            "is the tip free and the band right?"
        )
    edge = max(2, fb.size // 20)
    if peak_b[0] < edge or peak_b[0] >= fb.size - edge:
        raise ThermalFitError(
            f"the highest peak ({fb[peak_b[0]]:.4g} Hz) sits at the edge of the band "
            f"{band[0]:.4g}..{band[1]:.4g} Hz; centre the band on the resonance"
        )
    return band, fb, pb, int(peak_b[0])


def _fisher_scoring(
    fb: NDArray[np.float64], pb: NDArray[np.float64], theta: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Maximum-likelihood (A, f0, Q, B) by Fisher scoring with step halving, from ``theta``.

    Returns the estimate, the model S and its Jacobian there.
    """
    scale = np.abs(theta).copy()
    scale[3] = max(scale[3], 1e-3 * theta[0] * theta[2] ** 2)
    s, jac = _model_and_jacobian(fb, theta)
    nll = _nll(pb, s)
    converged = False
    for _ in range(100):
        w = 1.0 / s**2
        js = jac * scale
        h = js.T @ (js * w[:, None])
        g = js.T @ (w * (pb - s))
        try:
            step = np.linalg.solve(h, g) * scale
        except np.linalg.LinAlgError as exc:
            raise ThermalFitError(
                "the SHO fit is singular (no resolved peak?); check the band and the record"
            ) from exc
        lam = 1.0
        while lam > 1e-6:
            trial = theta + lam * step
            if trial[0] > 0 and trial[1] > 0 and trial[2] > 0:
                s_t, jac_t = _model_and_jacobian(fb, trial)
                if np.all(s_t > 0):
                    nll_t = _nll(pb, s_t)
                    if nll_t <= nll + 1e-12 * abs(nll):
                        break
            lam *= 0.5
        else:
            break
        theta, s, jac = trial, s_t, jac_t
        done = abs(nll - nll_t) <= 1e-10 * fb.size and np.all(
            np.abs(lam * step) <= 1e-7 * np.maximum(np.abs(theta), scale)
        )
        nll = nll_t
        if done:
            converged = True
            break
    if not converged:
        # the last accepted step may still have been tiny: accept if the gradient vanishes
        w = 1.0 / s**2
        g = (jac * scale).T @ (w * (pb - s))
        if not np.all(np.isfinite(theta)) or np.max(np.abs(g)) > 1e-6 * fb.size:
            raise ThermalFitError(
                "the SHO fit did not converge; check that the band holds one clean resonance"
            )
    return theta, s, jac


def _thermal_fit(
    f: NDArray[np.float64],
    fb: NDArray[np.float64],
    pb: NDArray[np.float64],
    band: tuple[float, float],
    theta: NDArray[np.float64],
    s: NDArray[np.float64],
    jac: NDArray[np.float64],
    nu: float,
) -> ThermalFit:
    """The fit at ``theta``: covariance (Fisher, times the bin correlation), <V^2>, chi^2."""
    a, f0, q, b = (float(v) for v in theta)
    if not (band[0] < f0 < band[1]):
        raise ThermalFitError(
            f"the fitted resonance {f0:.4g} Hz lies outside the band {band[0]:.4g}..{band[1]:.4g}"
            " Hz; centre the band on the resonance"
        )

    w = nu / s**2
    fisher = jac.T @ (jac * w[:, None])
    m_seg = _segment_from_resolution(f)
    # many-segment limit of the correlation factor (it depends on K only through (K - 1) / K)
    _, corr = welch_statistics(m_seg, 1000 * m_seg) if m_seg else (0.0, 1.0)
    try:
        cov = corr * np.linalg.inv(fisher)
    except np.linalg.LinAlgError as exc:
        raise ThermalFitError(
            "the SHO fit covariance is singular; the peak is not resolved"
        ) from exc
    ms = a * math.pi * f0 * q / 2.0
    grad = np.array([math.pi * f0 * q / 2, math.pi * a * q / 2, math.pi * a * f0 / 2, 0.0])
    ms_var = float(grad @ cov @ grad)
    resid = (pb - s) / (s / math.sqrt(nu))
    dof = max(fb.size - 4, 1)
    return ThermalFit(
        resonance_Hz=f0,
        resonance_stderr_Hz=math.sqrt(max(cov[1, 1], 0.0)),
        quality_factor=q,
        quality_factor_stderr=math.sqrt(max(cov[2, 2], 0.0)),
        amplitude_V2_per_Hz=a,
        floor_V2_per_Hz=b,
        mean_square_V2=ms,
        mean_square_stderr_V2=math.sqrt(max(ms_var, 0.0)),
        band_Hz=band,
        reduced_chi2=float(np.sum(resid**2) / dof),
        n_bins=int(fb.size),
        covariance=np.asarray(cov, dtype=np.float64),
        n_averages=nu,
    )


def _segment_from_resolution(f: NDArray[np.float64]) -> int:
    """Welch segment length M = fs / df, with fs = 2 f_max (one-sided PSD up to Nyquist)."""
    df = float(f[1] - f[0])
    m = int(round(2 * float(f[-1]) / df))
    if m % 2:  # odd M: f_max = (M - 1) / 2 * df
        m = int(round(2 * float(f[-1]) / df + 1))
    return m if m >= 16 else 0


@dataclass(frozen=True)
class SpringConstant:
    """Thermal-tune spring constant and its uncertainty budget (see :func:`spring_constant`).

    Attributes
    ----------
    spring_constant_N_per_m, stderr_N_per_m : float
        K and its standard error (N/m).
    relative_stderr_fit : float
        s(<V^2>) / <V^2> from the SHO fit.
    relative_stderr_sensitivity : float
        2 s(C_t) / C_t (K scales as C_t^-2).
    relative_stderr_temperature : float
        s(T) / T.
    optical_lever_factor : float
        beta used (0.8174 for mode 1 through a static InvOLS).
    temperature_K : float
        T used (K).
    """

    spring_constant_N_per_m: float
    stderr_N_per_m: float
    relative_stderr_fit: float
    relative_stderr_sensitivity: float
    relative_stderr_temperature: float
    optical_lever_factor: float
    temperature_K: float


def spring_constant(
    fit: ThermalFit,
    sensitivity_m_per_V: float,
    sensitivity_stderr_m_per_V: float = 0.0,
    temperature_K: float = ROOM_TEMPERATURE_K,
    temperature_stderr_K: float = 0.0,
    factor: float | None = None,
) -> SpringConstant:
    """Spring constant from a thermal tune: K = beta k_B T / (C_t^2 <V^2>).

    Hutter & Bechhoefer (1993) equipartition with the Butt-Jaschke factor beta (default
    :func:`~nbvs_ros.core.physics.cantilever.optical_lever_factor` (1) = 0.8174: mode 1 only, read
    with the static in-contact InvOLS C_t).  Relative errors add in quadrature:

        (s_K / K)^2 = (s_<V^2> / <V^2>)^2 + (2 s_C / C_t)^2 + (s_T / T)^2.

    Parameters
    ----------
    fit : ThermalFit
        SHO fit of the free lever's PSD (V^2/Hz).
    sensitivity_m_per_V : float
        Static InvOLS C_t (m/V), > 0.
    sensitivity_stderr_m_per_V : float, optional
        Its standard error (m/V), >= 0.
    temperature_K : float, optional
        T (K), > 0.
    temperature_stderr_K : float, optional
        Its standard error (K), >= 0.
    factor : float, optional
        beta override (e.g. for an end-loaded tip position or another mode), > 0.

    Returns
    -------
    SpringConstant

    Raises
    ------
    ThermalFitError
        Non-positive sensitivity / temperature / factor / mean square, negative stderrs.
    """
    beta = optical_lever_factor(1) if factor is None else float(factor)
    for name, value in (
        ("sensitivity_m_per_V", sensitivity_m_per_V),
        ("temperature_K", temperature_K),
        ("factor", beta),
        ("fit.mean_square_V2", fit.mean_square_V2),
    ):
        if not (math.isfinite(value) and value > 0):
            raise ThermalFitError(f"{name} = {value!r} must be a finite number > 0")
    for name, value in (
        ("sensitivity_stderr_m_per_V", sensitivity_stderr_m_per_V),
        ("temperature_stderr_K", temperature_stderr_K),
    ):
        if not (math.isfinite(value) and value >= 0):
            raise ThermalFitError(f"{name} = {value!r} must be a finite number >= 0")
    k = beta * BOLTZMANN_J_PER_K * temperature_K / (sensitivity_m_per_V**2 * fit.mean_square_V2)
    r_fit = fit.mean_square_stderr_V2 / fit.mean_square_V2
    r_sens = 2.0 * sensitivity_stderr_m_per_V / sensitivity_m_per_V
    r_temp = temperature_stderr_K / temperature_K
    return SpringConstant(
        spring_constant_N_per_m=k,
        stderr_N_per_m=k * math.sqrt(r_fit**2 + r_sens**2 + r_temp**2),
        relative_stderr_fit=r_fit,
        relative_stderr_sensitivity=r_sens,
        relative_stderr_temperature=r_temp,
        optical_lever_factor=beta,
        temperature_K=float(temperature_K),
    )
