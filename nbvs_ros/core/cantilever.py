"""The cantilever's free motion: thermal noise and van der Waals attraction, without ROS.

STAND-IN, REPLACED ON MERGE: a minimal implementation with the exact signatures of the
issue-14 ``core.cantilever`` module (written in parallel), so that sim_plant's
``/nbvs/rig/acquire`` can be built and tested now.  Only these three names are used.

Thermal motion of the first flexural mode (equipartition, Butt & Jaschke 1995): the tip
deflection z has <z^2> = 0.971 k_B T / K.  The optical lever reads the end slope; with a
sensitivity C_t calibrated statically (end load) the first mode reads z* = z / chi, chi =
1.09, so the photodiode volts V = z* / C_t have

    <V^2> = 0.971 k_B T / (K (chi C_t)^2)      (= 0.817 k_B T / (K C_t^2)).

The spectrum is a simple harmonic oscillator's, S(f) ~ 1 / ((f0^2 - f^2)^2 + (f f0 / Q)^2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

#: Boltzmann constant (J/K, exact since SI 2019).
K_B_J_PER_K = 1.380649e-23
#: Share of the thermal mean square deflection in the first mode of a rectangular lever.
FIRST_MODE_FRACTION = 0.971
#: Optical-lever factor chi of the first mode (slope read with a static calibration).
CHI_FIRST_MODE = 1.09


class CantileverError(ValueError):
    """A bad cantilever or record parameter (one line naming it and the fix)."""


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise CantileverError(f"{name} must be finite and > 0, got {value!r}")


@dataclass(frozen=True)
class Cantilever:
    """A lever's first mode: stiffness K (N/m), resonance f0 (Hz), quality Q, temperature T (K)."""

    spring_constant_N_per_m: float
    resonance_Hz: float = 30e3
    quality_factor: float = 20.0
    temperature_K: float = 298.15

    def __post_init__(self) -> None:
        for name in ("spring_constant_N_per_m", "resonance_Hz", "quality_factor", "temperature_K"):
            _positive(name, getattr(self, name))


def thermal_photodiode_record(
    lever: Cantilever,
    sensitivity_m_per_V: float,
    sample_rate_Hz: float,
    n_samples: int,
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """Free first-mode thermal motion as read by the optical lever (V), zero mean.

    Frequency-domain synthesis: white Gaussian noise shaped by |H(f)| ~ sqrt(S_SHO(f)) on
    the circular frequency grid of ``n_samples`` at ``sample_rate_Hz``, normalised so that
    the expected variance is exactly 0.971 k_B T / (K (1.09 C_t)^2) (V^2) whatever the rate
    (the part of the spectrum above Nyquist is folded in, as sampling folds it).  The DC bin
    is zero, so the record's mean is exactly 0.
    """
    _positive("sensitivity_m_per_V", sensitivity_m_per_V)
    _positive("sample_rate_Hz", sample_rate_Hz)
    n = int(n_samples)
    if n < 1:
        raise CantileverError(f"n_samples must be >= 1, got {n_samples!r}")
    var_V2 = (
        FIRST_MODE_FRACTION
        * K_B_J_PER_K
        * lever.temperature_K
        / lever.spring_constant_N_per_m
        / (CHI_FIRST_MODE * sensitivity_m_per_V) ** 2
    )
    if n == 1:
        return np.zeros(1)
    f0, q = lever.resonance_Hz, lever.quality_factor

    def shape(f: NDArray[np.floating]) -> NDArray[np.float64]:
        s = np.asarray(1.0 / ((f0**2 - f**2) ** 2 + (f * f0 / q) ** 2), dtype=float)
        s[f == 0] = 0.0
        return s

    full = shape(np.abs(np.fft.fftfreq(n, 1.0 / sample_rate_Hz)))
    gain = np.sqrt(shape(np.fft.rfftfreq(n, 1.0 / sample_rate_Hz)) * var_V2 / full.mean())
    white = np.fft.rfft(rng.standard_normal(n))
    return np.fft.irfft(white * gain, n)


def van_der_waals_deflection_m(
    gap_m: float, hamaker_constant_J: float, tip_radius_m: float, spring_constant_N_per_m: float
) -> float | None:
    """Static deflection (m, <= 0: toward the surface) of a sphere-plane vdW attraction.

    F(D) = -H R / (6 D^2) at tip-sample distance D = gap + d; equilibrium K d = F(gap + d).
    A stable equilibrium exists while gap >= 1.5 D*, D* = (H R / (3 K))^(1/3) (where the
    force gradient H R / (3 D^3) reaches K); closer, the tip snaps in: None.  H = 0: 0.
    """
    if hamaker_constant_J < 0 or not math.isfinite(hamaker_constant_J):
        raise CantileverError(
            f"hamaker_constant_J must be finite and >= 0, got {hamaker_constant_J!r}"
        )
    if hamaker_constant_J == 0:
        return 0.0 if gap_m > 0 else None
    _positive("tip_radius_m", tip_radius_m)
    _positive("spring_constant_N_per_m", spring_constant_N_per_m)
    if not gap_m > 0:
        return None
    a = hamaker_constant_J * tip_radius_m / (6.0 * spring_constant_N_per_m)
    d_star = (2.0 * a) ** (1.0 / 3.0)
    if gap_m < 1.5 * d_star:
        return None
    lo, hi = d_star, gap_m  # g(D) = D + a / D^2 increases on [D*, gap]; g(gap) > gap
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid + a / mid**2 < gap_m:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi) - gap_m
