"""Cantilever beam-theory constants and a thermal-noise simulation of the first flexural mode.

Arrays in, arrays or floats out; no ROS.  SI units throughout (m, s, N, K, J).

Beam theory (uniform rectangular Euler-Bernoulli beam, clamped at x = 0, free at x = L,
dimensionless position xi = x / L):

* mode shapes phi_n(xi) = cosh(a xi) - cos(a xi) - sigma_n (sinh(a xi) - sin(a xi)),
  sigma_n = (cosh a + cos a) / (sinh a + sin a), with a = alpha_n the n-th positive root of
  1 + cos(a) cosh(a) = 0 (:func:`mode_eigenvalue`; alpha_1 = 1.8751);
* equipartition per mode, written for the physical end deflection z_n of a lever of static end
  stiffness K: <z_n^2> = (12 / alpha_n^4) k_B T / K (:func:`modal_energy_fraction`;
  0.9707 for mode 1; the fractions of all modes add up to 1, the static compliance);
* the optical lever measures the end *slope*, and its sensitivity (InvOLS) is calibrated on a
  static, end-loaded beam in contact, whose slope per end deflection is 3 / (2 L).  A free
  vibration of mode n has slope per end deflection phi_n'(1) / (phi_n(1) L), so the deflection
  read with the static InvOLS is z*_n = z_n / chi_n with
  chi_n = (3/2) / (phi_n'(1) / phi_n(1)) (:func:`optical_lever_chi`; chi_1 = 1.090);
* hence K = [(12 / alpha_n^4) / chi_n^2] k_B T / <z*_n^2> (:func:`optical_lever_factor`;
  0.8174 for mode 1, Butt & Jaschke 1995).

Simulation: :func:`thermal_deflection_record` draws the end deflection of mode 1 as an
underdamped Langevin oscillator, exactly discretised (no integration error at any sample
rate), and :func:`thermal_photodiode_record` converts it to the photodiode voltage read
through a static InvOLS.  :func:`van_der_waals_deflection_m` and :func:`snap_in_gap_m` give
the static pull of a sphere-plane van der Waals force and the jump-to-contact distance.

References
----------
H.-J. Butt and M. Jaschke, "Calculation of thermal noise in atomic force microscopy",
Nanotechnology 6, 1 (1995).
J. L. Hutter and J. Bechhoefer, "Calibration of atomic-force microscope tips",
Rev. Sci. Instrum. 64, 1868 (1993).
J. L. Hutter, "Comment on tilt of atomic force microscope cantilevers: effect on spring
constant and adhesion measurements", Langmuir 21, 2630 (2005).
J. N. Israelachvili, Intermolecular and Surface Forces, 3rd ed. (Academic Press, 2011),
sphere-plane van der Waals force F = -H R / (6 D^2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np
from numpy.typing import NDArray
from scipy import linalg, optimize

from ..model.rig import ROOM_TEMPERATURE_K
from ._thermal_kernels import sho_state_recursion

__all__ = [
    "BOLTZMANN_J_PER_K",
    "Cantilever",
    "mode_eigenvalue",
    "mode_shape",
    "modal_energy_fraction",
    "optical_lever_chi",
    "optical_lever_factor",
    "snap_in_gap_m",
    "thermal_deflection_record",
    "thermal_photodiode_record",
    "van_der_waals_deflection_m",
]

#: Boltzmann constant k_B (J/K), exact in the 2019 SI.
BOLTZMANN_J_PER_K = 1.380649e-23

#: Highest mode for which the beam functions are evaluated (double precision stays accurate).
_MAX_MODE = 30


def _positive_finite(name: str, value: float, fix: str) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} = {value!r} must be a finite number > 0; {fix}")


@dataclass(frozen=True)
class Cantilever:
    """A cantilever's first flexural mode as a damped harmonic oscillator in a heat bath.

    Parameters
    ----------
    spring_constant_N_per_m : float
        Static end stiffness K (N/m), > 0.  Default 0.065 N/m.
    resonance_Hz : float
        Undamped resonance f0 = w0 / (2 pi) of mode 1 (Hz), > 0.  Default 30 kHz.
    quality_factor : float
        Q = w0 m / gamma of mode 1, > 0 (underdamped for Q > 1/2).  Default 20.
    temperature_K : float
        Bath temperature T (K), > 0.  Default room temperature
        (:data:`~nbvs_ros.core.model.rig.ROOM_TEMPERATURE_K`).

    Raises
    ------
    ValueError
        One line naming the field, the allowed range and the fix.
    """

    spring_constant_N_per_m: float = 0.065
    resonance_Hz: float = 30e3
    quality_factor: float = 20.0
    temperature_K: float = ROOM_TEMPERATURE_K

    def __post_init__(self) -> None:
        _positive_finite(
            "Cantilever.spring_constant_N_per_m",
            self.spring_constant_N_per_m,
            "give the static end stiffness in N/m (e.g. 0.065)",
        )
        _positive_finite(
            "Cantilever.resonance_Hz",
            self.resonance_Hz,
            "give the first free resonance in Hz (e.g. 30e3)",
        )
        _positive_finite(
            "Cantilever.quality_factor",
            self.quality_factor,
            "give the first mode's quality factor (e.g. 20 in air)",
        )
        _positive_finite(
            "Cantilever.temperature_K",
            self.temperature_K,
            f"give the absolute temperature in kelvin (e.g. {ROOM_TEMPERATURE_K})",
        )

    @property
    def mean_square_deflection_m2(self) -> float:
        """<z_1^2> = (12 / alpha_1^4) k_B T / K (m^2), the physical end deflection of mode 1."""
        return (
            modal_energy_fraction(1)
            * BOLTZMANN_J_PER_K
            * self.temperature_K
            / self.spring_constant_N_per_m
        )


def _check_mode(mode: int) -> int:
    if (
        isinstance(mode, bool)
        or not isinstance(mode, int | np.integer)
        or not 1 <= mode <= _MAX_MODE
    ):
        raise ValueError(
            f"mode = {mode!r} must be an integer in 1..{_MAX_MODE}; use 1 for the fundamental"
        )
    return int(mode)


@cache
def _eigenvalue(mode: int) -> float:
    # 1 + cos a cosh a = 0  <=>  cos a + 1 / cosh a = 0 (same roots, no overflow); exactly one
    # root in each interval [(n - 1) pi, n pi].
    def f(a: float) -> float:
        return math.cos(a) + 1.0 / math.cosh(a)

    root = optimize.brentq(f, (mode - 1) * math.pi, mode * math.pi, xtol=1e-15, rtol=1e-15)
    return float(root)


def mode_eigenvalue(mode: int = 1) -> float:
    """Eigenvalue alpha_n of the n-th flexural mode of a clamped-free Euler-Bernoulli beam.

    alpha_n is the n-th positive root of 1 + cos(alpha) cosh(alpha) = 0, found with Brent's
    method (alpha_1 = 1.87510, alpha_2 = 4.69409, alpha_n -> (n - 1/2) pi).  The resonance
    frequencies scale as f_n / f_1 = (alpha_n / alpha_1)^2.

    Parameters
    ----------
    mode : int, optional
        Mode number n >= 1 (default 1).

    Returns
    -------
    float
        alpha_n (dimensionless, in units of 1 / L).
    """
    return _eigenvalue(_check_mode(mode))


def _sigma_terms(a: float) -> tuple[float, float]:
    """sigma = (cosh a + cos a) / (sinh a + sin a) and 1 - sigma computed without cancellation."""
    den = math.sinh(a) + math.sin(a)
    sigma = (math.cosh(a) + math.cos(a)) / den
    one_minus = (math.sin(a) - math.cos(a) - math.exp(-a)) / den
    return sigma, one_minus


def mode_shape(xi: NDArray[np.float64] | float, mode: int = 1) -> NDArray[np.float64]:
    """Mode shape phi_n(xi) of a clamped-free beam at dimensionless position xi = x / L.

    phi_n(xi) = cosh(a xi) - cos(a xi) - sigma_n (sinh(a xi) - sin(a xi)),
    sigma_n = (cosh a + cos a) / (sinh a + sin a), a = alpha_n; evaluated in the equivalent
    cancellation-free form exp(-a xi) + (1 - sigma_n) sinh(a xi) - cos(a xi) + sigma_n sin(a xi).
    Normalised so that phi_n(1) = +-2 (the free end), phi_n(0) = phi_n'(0) = 0.

    Parameters
    ----------
    xi : array_like
        Position(s) along the beam, 0 (clamp) .. 1 (free end).
    mode : int, optional
        Mode number n >= 1.

    Returns
    -------
    ndarray
        phi_n(xi) (dimensionless).
    """
    a = mode_eigenvalue(mode)
    sigma, one_minus = _sigma_terms(a)
    x = a * np.asarray(xi, dtype=float)
    return np.asarray(
        np.exp(-x) + one_minus * np.sinh(x) - np.cos(x) + sigma * np.sin(x), dtype=float
    )


def _end_slope_ratio(mode: int) -> float:
    """phi_n'(1) / phi_n(1) in units of 1 / L (slope per end deflection of mode n)."""
    a = mode_eigenvalue(mode)
    sigma, one_minus = _sigma_terms(a)
    phi = math.exp(-a) + one_minus * math.sinh(a) - math.cos(a) + sigma * math.sin(a)
    dphi = a * (-math.exp(-a) + one_minus * math.cosh(a) + math.sin(a) + sigma * math.cos(a))
    return dphi / phi


def modal_energy_fraction(mode: int = 1) -> float:
    """Fraction 12 / alpha_n^4 of the static thermal end deflection carried by mode n.

    Equipartition of mode n (modal stiffness K alpha_n^4 / 12 for the end deflection, Butt &
    Jaschke 1995) gives <z_n^2> = (12 / alpha_n^4) k_B T / K, K the static end stiffness;
    0.9707 for mode 1.  Summed over all modes the fractions give 1 (sum of modal compliances =
    static compliance).

    Parameters
    ----------
    mode : int, optional
        Mode number n >= 1.

    Returns
    -------
    float
        12 / alpha_n^4 (dimensionless).
    """
    return 12.0 / mode_eigenvalue(mode) ** 4


def optical_lever_chi(mode: int = 1) -> float:
    """Optical-lever slope ratio chi_n between a static end-loaded beam and free mode n.

    The photodiode reads the end slope.  A static end load bends the beam as
    w(x) = z (3 x^2 L - x^3) / (2 L^3), slope / end deflection = 3 / (2 L); mode n has
    slope / end deflection = phi_n'(1) / (phi_n(1) L).  The ratio

        chi_n = (3 / 2) / (phi_n'(1) / phi_n(1))

    is the factor by which a static (in-contact) InvOLS misreads a free vibration of mode n:
    z*_n = z_n / chi_n.  chi_1 = 1.090 (Butt & Jaschke 1995; Hutter 2005), chi_2 = 0.313.

    Parameters
    ----------
    mode : int, optional
        Mode number n >= 1.

    Returns
    -------
    float
        chi_n (dimensionless).
    """
    return 1.5 / _end_slope_ratio(_check_mode(mode))


def optical_lever_factor(mode: int = 1) -> float:
    """Thermal-tune factor beta_n in K = beta_n k_B T / <z*_n^2> (static-InvOLS deflection).

    With <z_n^2> = (12 / alpha_n^4) k_B T / K and z*_n = z_n / chi_n,

        beta_n = (12 / alpha_n^4) / chi_n^2,

    0.8174 for mode 1 (Butt & Jaschke 1995, eq. 13; the Hutter-Bechhoefer equipartition
    K = k_B T / <z^2> corrected for the mode shape and the optical lever).

    Parameters
    ----------
    mode : int, optional
        Mode number n >= 1.

    Returns
    -------
    float
        beta_n (dimensionless).
    """
    return modal_energy_fraction(mode) / optical_lever_chi(mode) ** 2


def _check_record_args(sample_rate_Hz: float, n_samples: int) -> None:
    _positive_finite("sample_rate_Hz", sample_rate_Hz, "give the sample rate in Hz")
    if isinstance(n_samples, bool) or not isinstance(n_samples, int | np.integer) or n_samples < 1:
        raise ValueError(f"n_samples = {n_samples!r} must be an integer >= 1")


def _sho_transition(
    omega0_rad_per_s: float, quality_factor: float, dt_s: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Phi and the Cholesky factor of Qd in the scaled state (z / sigma_z, v / (w0 sigma_z)).

    In the scaled state the stationary covariance is the identity, so Qd = I - Phi Phi^T.
    """
    w0 = omega0_rad_per_s
    # d/dt [z, v / w0] = w0 [[0, 1], [-1, -1/Q]] [z, v / w0]
    a = w0 * np.array([[0.0, 1.0], [-1.0, -1.0 / quality_factor]])
    phi = np.asarray(linalg.expm(a * dt_s), dtype=float)
    qd = np.eye(2) - phi @ phi.T
    qd = 0.5 * (qd + qd.T)
    evals, evecs = np.linalg.eigh(qd)
    root = evecs * np.sqrt(np.clip(evals, 0.0, None))  # root @ root.T = qd (PSD square root)
    return phi, np.asarray(root, dtype=float)


def thermal_deflection_record(
    lever: Cantilever, sample_rate_Hz: float, n_samples: int, rng: np.random.Generator
) -> NDArray[np.float64]:
    """Thermal end deflection z_1(t_k) of mode 1, sampled instantaneously at t_k = k / fs.

    Mode 1 is the Langevin oscillator z'' + (w0 / Q) z' + w0^2 z = xi(t) / m_eff with white
    thermal force xi, whose stationary state covariance is
    P_inf = diag(f k_B T / K, f k_B T w0^2 / K), f = :func:`modal_energy_fraction` (1).
    The state x = [z, v] is propagated exactly between samples,

        x_{k+1} = Phi x_k + w_k,   Phi = exp(A / fs),   w_k ~ N(0, Qd),
        Qd = P_inf - Phi P_inf Phi^T,

    with A = [[0, 1], [-w0^2, -w0 / Q]]; x_0 is a draw from N(0, P_inf), so the record is
    stationary from its first sample.  Its autocorrelation is the SHO closed form
    R(tau) = <z^2> exp(-w0 tau / (2 Q)) [cos(wd tau) + sin(wd tau) / (2 Q sqrt(1 - 1/(4 Q^2)))],
    wd = w0 sqrt(1 - 1 / (4 Q^2)) (Q > 1/2).

    Parameters
    ----------
    lever : Cantilever
        Stiffness, resonance, Q and temperature.
    sample_rate_Hz : float
        Sample rate fs (Hz), > 0.
    n_samples : int
        Number of samples, >= 1.
    rng : numpy.random.Generator
        Source of the thermal noise (the record is a deterministic function of its state).

    Returns
    -------
    ndarray, shape (n_samples,)
        Physical end deflection z_1 (m), positive = away from the surface.
    """
    _check_record_args(sample_rate_Hz, n_samples)
    sigma_m = math.sqrt(lever.mean_square_deflection_m2)
    w0 = 2.0 * math.pi * lever.resonance_Hz
    phi, root = _sho_transition(w0, lever.quality_factor, 1.0 / sample_rate_Hz)
    n = int(n_samples)
    x0 = rng.standard_normal(2)
    w = rng.standard_normal((n, 2)) @ root.T
    out = np.empty(n, dtype=float)
    sho_state_recursion(phi, np.ascontiguousarray(w), x0, out)
    out *= sigma_m
    return out


def thermal_photodiode_record(
    lever: Cantilever,
    sensitivity_m_per_V: float,
    sample_rate_Hz: float,
    n_samples: int,
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """Photodiode voltage of the thermal mode-1 vibration read through a static InvOLS.

    V = z*_1 / C_t = z_1 / (chi_1 C_t), C_t the static (in-contact) sensitivity and chi_1 =
    :func:`optical_lever_chi` (1), so that <V^2> = beta_1 k_B T / (K C_t^2) with beta_1 =
    :func:`optical_lever_factor` (1) = 0.8174.  No detector noise is added.

    Parameters
    ----------
    lever : Cantilever
        The simulated lever (the truth of a thermal-tune calibration).
    sensitivity_m_per_V : float
        Static InvOLS C_t (m/V), > 0.
    sample_rate_Hz : float
        Sample rate (Hz).
    n_samples : int
        Number of samples.
    rng : numpy.random.Generator
        Noise source.

    Returns
    -------
    ndarray, shape (n_samples,)
        Photodiode (deflection) signal (V).
    """
    _positive_finite(
        "sensitivity_m_per_V", sensitivity_m_per_V, "give the static InvOLS in m/V (e.g. 70e-9)"
    )
    z = thermal_deflection_record(lever, sample_rate_Hz, n_samples, rng)
    return z / (optical_lever_chi(1) * sensitivity_m_per_V)


def _check_vdw_args(
    hamaker_constant_J: float, tip_radius_m: float, spring_constant_N_per_m: float
) -> None:
    if not (math.isfinite(hamaker_constant_J) and hamaker_constant_J >= 0):
        raise ValueError(
            f"hamaker_constant_J = {hamaker_constant_J!r} must be finite and >= 0 "
            "(attractive; typical 1e-20 .. 1e-19 J)"
        )
    _positive_finite("tip_radius_m", tip_radius_m, "give the tip radius in m (e.g. 20e-9)")
    _positive_finite(
        "spring_constant_N_per_m", spring_constant_N_per_m, "give the lever stiffness in N/m"
    )


def snap_in_gap_m(
    hamaker_constant_J: float, tip_radius_m: float, spring_constant_N_per_m: float
) -> float:
    """Undeflected tip-surface gap at which a sphere-plane van der Waals pull snaps the tip in.

    With F(D) = -H R / (6 D^2) at separation D = gap - u (u = |deflection|), equilibrium is
    K u = H R / (6 (gap - u)^2); it loses stability where dF/dD = K, i.e. at
    D* = (H R / (3 K))^(1/3), u* = D* / 2, hence

        gap* = (3/2) D* = (9 H R / (8 K))^(1/3).

    Parameters
    ----------
    hamaker_constant_J : float
        Hamaker constant H (J), >= 0.
    tip_radius_m : float
        Tip (sphere) radius R (m), > 0.
    spring_constant_N_per_m : float
        Lever stiffness K (N/m), > 0.

    Returns
    -------
    float
        gap* (m); 0.0 for H = 0.
    """
    _check_vdw_args(hamaker_constant_J, tip_radius_m, spring_constant_N_per_m)
    return (9.0 * hamaker_constant_J * tip_radius_m / (8.0 * spring_constant_N_per_m)) ** (1 / 3)


def van_der_waals_deflection_m(
    gap_m: float, hamaker_constant_J: float, tip_radius_m: float, spring_constant_N_per_m: float
) -> float | None:
    """Static free-lever deflection under a sphere-plane van der Waals pull, or None (snap-in).

    Solves K d = -H R / (6 (gap + d)^2) for the stable branch d in (-gap/3, 0] (d < 0 = toward
    the surface; the tip-surface separation is gap + d).  With u = -d and t = u / gap this is
    t (1 - t)^2 = H R / (6 K gap^3), whose left side rises to 4/27 at t = 1/3; beyond that
    (gap <= :func:`snap_in_gap_m`) there is no stable solution and the tip jumps to contact.

    Parameters
    ----------
    gap_m : float
        Distance between the undeflected tip and the surface (m), > 0.
    hamaker_constant_J : float
        Hamaker constant H (J), >= 0.
    tip_radius_m : float
        Tip radius R (m), > 0.
    spring_constant_N_per_m : float
        Lever stiffness K (N/m), > 0.

    Returns
    -------
    float or None
        Deflection d (m, <= 0); 0.0 when H = 0; None inside the snap-in distance.
    """
    _positive_finite("gap_m", gap_m, "the tip must be out of contact (gap > 0)")
    _check_vdw_args(hamaker_constant_J, tip_radius_m, spring_constant_N_per_m)
    if hamaker_constant_J == 0.0:
        return 0.0
    r = hamaker_constant_J * tip_radius_m / (6.0 * spring_constant_N_per_m * gap_m**3)
    if r >= 4.0 / 27.0:
        return None
    t = optimize.brentq(lambda s: s * (1.0 - s) ** 2 - r, 0.0, 1.0 / 3.0, xtol=1e-16, rtol=1e-15)
    return -float(t) * gap_m
