"""Static indentation h0 when the contact points are unknown (DC identity of paper Eq. 8).

The dynamic indentation h_dyn is known up to a constant h0; the DC identity
mean((h_dyn + h0)^m) = C J0 mean(P) fixes it once J0 is known.  ``static_offset_from_dc`` solves
it for a given J0; ``self_consistent_static`` iterates it with the J0 of a fit of the spectrum
of (h_dyn + h0)^m (the fit is passed in as ``fit_J0``, so this module does not depend on the
Prony fit); ``initial_static_offset`` is the linearised first guess.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..model.rig import Sampling
from .compliance import ComplianceSpectrum, compliance_spectrum, default_band, indentation_power

#: Record timing defaults; the single source is :mod:`nbvs_ros.core.model.rig`.
_SAMPLING = Sampling()


def static_offset_from_dc(
    h_dyn_m: ArrayLike,
    force_N: ArrayLike,
    contact_constant: float,
    J0_per_Pa: float,
    exponent: float = 1.5,
) -> float:
    """Offset h0 (m) such that mean((h_dyn + h0)^m) = C J0 mean(P) (DC of Eq. 8).

    ``contact_constant`` is the indenter's C (m^(m-2); C1 for the spherical tip) and
    ``exponent`` its m (default 3/2, the spherical tip).  The left side is increasing in h0
    for h0 >= -min(h_dyn), so the root is unique; solved by bracketing and Brent's method.
    """
    from scipy.optimize import brentq  # noqa: PLC0415 - scipy.optimize (0.7 s); only fits need it

    hd = np.asarray(h_dyn_m, dtype=float)
    target = contact_constant * J0_per_Pa * float(np.mean(np.asarray(force_N, dtype=float)))
    if not target > 0:
        raise ValueError(f"DC identity needs C J0 mean(P) > 0, got {target:.3g}")
    lo = -float(hd.min())

    def g(h0: float) -> float:
        return float(np.mean(np.maximum(hd + h0, 0.0) ** exponent)) - target

    span = max(float(np.ptp(hd)), target ** (1.0 / exponent), 1e-15)
    hi = lo + span
    while g(hi) < 0:
        hi = lo + 2.0 * (hi - lo)
    if g(lo) >= 0:
        return lo
    return float(brentq(g, lo, hi, xtol=1e-15 * max(abs(hi), 1e-12), rtol=1e-14, maxiter=200))


@dataclass(frozen=True)
class StaticSolution:
    """Result of ``self_consistent_static``: offset h0 (m), J0 (1/Pa) and the iteration log."""

    offset_m: float
    J0_per_Pa: float
    n_iterations: int
    converged: bool
    history_m: tuple[float, ...]


def initial_static_offset(
    h_dyn_m: ArrayLike,
    force_N: ArrayLike,
    sample_rate_Hz: float,
    f_max_Hz: float = _SAMPLING.cutoff_Hz,
    exponent: float = 1.5,
) -> float:
    """First guess h0 = m G_low mean(P) (m), m the indenter's exponent (3/2 by default).

    Linearising h^m about h0: the low-frequency transfer G = dh/dP is C J0 / (m h0^(m-1))
    and h0^m = C J0 mean(P), hence h0 = m G mean(P) (1.5 G mean(P) for the spherical tip).
    G is the real H1 transfer of the dynamic indentation over the lowest decade of the band.
    """
    hd = np.asarray(h_dyn_m, dtype=float)
    p = np.asarray(force_N, dtype=float)
    n = p.size
    X, Y = np.fft.rfft(p - p.mean()), np.fft.rfft(hd - hd.mean())
    f = np.fft.rfftfreq(n, 1.0 / sample_rate_Hz)
    f_lo = default_band(n, sample_rate_Hz, f_max_Hz)[0]
    sel = (f >= f_lo) & (f <= max(10 * f_lo, f_lo + 20 * f[1]))
    G = float(np.real(np.sum(np.conj(X[sel]) * Y[sel]) / np.sum(np.abs(X[sel]) ** 2)))
    guess = exponent * G * float(p.mean())
    return max(guess, -float(hd.min()) * 1.001 + 1e-15)


def self_consistent_static(
    h_dyn_m: ArrayLike,
    force_N: ArrayLike,
    sample_rate_Hz: float,
    contact_constant: float,
    fit_J0: Callable[[ComplianceSpectrum], float],
    *,
    exponent: float = 1.5,
    spectrum_kwargs: Mapping[str, Any] | None = None,
    h0_initial_m: float | None = None,
    rtol: float = 1e-7,
    max_iter: int = 40,
) -> StaticSolution:
    """Static indentation when the contact points are unknown (DC identity with fitted J0).

    ``h_dyn_m`` is the indentation up to an unknown constant; ``contact_constant`` and
    ``exponent`` are the indenter's C and m (default: the spherical tip, m = 3/2).  Iterates
    h0 -> spectrum of (h_dyn + h0)^m -> fitted J0 = ``fit_J0(spectrum)`` -> new h0 from
    ``static_offset_from_dc``.  The plain iteration contracts by about (m - 1)/m per step in
    log h0 (J0 scales like h0^(m-1): 1/3 for the spherical tip, 1/2 for a cone; a flat punch's
    J0 does not depend on h0, so it converges at once); a secant step on log h0 accelerates it
    to a few iterations.
    """
    hd = np.asarray(h_dyn_m, dtype=float)
    p = np.asarray(force_N, dtype=float)
    kw = dict(spectrum_kwargs or {})
    kw.setdefault("detect", True)
    f_max = kw.get("f_max_Hz", _SAMPLING.cutoff_Hz)
    h0 = (
        h0_initial_m
        if h0_initial_m is not None
        else initial_static_offset(hd, p, sample_rate_Hz, f_max, exponent)
    )
    h0 = max(h0, -float(hd.min()) * 1.001 + 1e-15)

    def step(h0_: float) -> tuple[float, float]:
        hm, _ = indentation_power(np.maximum(hd + h0_, 0.0), exponent)
        spec = compliance_spectrum(p, hm, sample_rate_Hz, contact_constant, exponent=exponent, **kw)
        J0 = float(fit_J0(spec))
        return static_offset_from_dc(hd, p, contact_constant, J0, exponent), J0

    history = [h0]
    xs: list[float] = []
    gs: list[float] = []
    J0 = float("nan")
    for it in range(1, max_iter + 1):
        new, J0 = step(h0)
        x, gx = np.log(h0), np.log(new) - np.log(h0)
        xs.append(x)
        gs.append(gx)
        if abs(new - h0) <= rtol * abs(new):
            history.append(new)
            return StaticSolution(new, J0, it, True, tuple(history))
        if len(xs) >= 2 and gs[-1] != gs[-2]:
            x_next = xs[-1] - gs[-1] * (xs[-1] - xs[-2]) / (gs[-1] - gs[-2])
            # keep the secant step safe: no further than 3x the plain step
            plain = np.log(new)
            if not np.isfinite(x_next) or abs(x_next - x) > 3 * abs(plain - x):
                x_next = plain
            h0 = float(np.exp(x_next))
        else:
            h0 = new
        h0 = max(h0, -float(hd.min()) * 1.001 + 1e-15)
        history.append(h0)
    return StaticSolution(h0, J0, max_iter, False, tuple(history))
