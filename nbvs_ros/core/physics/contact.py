"""Viscoelastic (Lee-Radok) contact of a power-law indenter, in recursive Prony form.

Lee-Radok (paper Eq. 8-9 in the time domain, generalised to the indenters of
:mod:`.indenter`):

    h^m(t) = C * integral_0^t J(t - s) dP(s)

with m = 3/2 and C = C1 = 3 (1 - nu^2) / (4 sqrt(R)) for the paper's spherical tip
(paraboloid), m = 2 for a cone, m = 1 for a flat punch.  J(t) = J0 + sum_i J_i exp(-t/tau_i)
(Eq. 10).  Writing q_i(t) = int exp(-(t-s)/tau_i) dP(s) gives h^m = C (J0 P + sum_i J_i q_i),
and for P linear over a step dt (slope dP/dt)

    q_i <- a_i q_i + b_i dP,     a_i = exp(-dt/tau_i),   b_i = (tau_i/dt) (1 - a_i),

which is exact for piecewise-linear P.  Eliminating the new q_i:

    h^m = C (A P + B),  A = J0 + sum_i J_i b_i  (between J(0) and J0, > 0),
                        B = sum_i J_i (a_i q_i - b_i P_prev)  (load history).

In the displacement-driven plant, delta = d + h and P = k d, so with c = C A k and
e = C (A k delta + B) the indentation solves h^m + c h - e = 0, increasing in h >= 0, hence a
unique positive root when e > 0 (:func:`._kernels.contact_root`):

* m = 3/2: s = sqrt(h), s^3 + c s^2 - e = 0 (convex in s; Newton),
* m = 2: h = 2 e / (c + sqrt(c^2 + 4 e)) (the quadratic's root, cancellation-free),
* m = 1: h = e / (1 + c).

Limitation: Lee-Radok assumes a non-decreasing contact area (for the flat punch the area is
constant once in contact).  The plant applies the formula for any load history and treats
"no positive root" or "root deeper than delta" as loss of contact (P = d = h = 0), which is
only a heuristic for retraction; the measurement keeps the tip loaded (preload >= 5x rms) so
it never leaves this regime.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from ..model.indenter import Indenter
from ..model.prony import PronySeries
from ..model.rig import Tip, as_indenter
from ._kernels import lee_radok_force_block


def prony_step_coefficients(
    prony: PronySeries, dt_s: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """(a_i, b_i, A) of the piecewise-linear Prony recursion for a step of dt_s (s)."""
    if not (np.isfinite(dt_s) and dt_s > 0):
        raise ValueError(f"dt_s must be finite and > 0 s, got {dt_s}")
    tau = np.asarray(prony.tau_s, dtype=float)
    J = np.asarray(prony.J_per_Pa, dtype=float)
    x = dt_s / tau
    a = np.exp(-x)
    b = -np.expm1(-x) / x
    A = float(prony.J0_per_Pa + np.sum(J * b))
    return a, b, A


def lee_radok_hm_from_force(
    force_N: ArrayLike, dt_s: float, prony: PronySeries, constant: float
) -> NDArray[np.float64]:
    """h^m(t_n) = C int J dP (m^m) for a prescribed force P(t_n), linear between samples.

    Force-driven Lee-Radok (Eq. 9-10) for any indenter (``constant`` = its C, in m^(m-2)),
    exact for piecewise-linear P with P(0-) = 0; pass a finer grid to model faster loads.  A
    jump P(0) != 0 at the first sample is treated as a ramp from 0 over the interval before it.
    """
    P = np.ascontiguousarray(force_N, dtype=float)
    if P.ndim != 1 or not np.all(np.isfinite(P)):
        raise ValueError("force_N must be a finite 1-D array of newtons")
    a, b, _ = prony_step_coefficients(prony, dt_s)
    J = np.ascontiguousarray(prony.J_per_Pa, dtype=float)
    q = np.zeros(J.size)
    out = np.empty_like(P)
    lee_radok_force_block(P, J, a, b, float(prony.J0_per_Pa), q, 0.0, out)
    return constant * out


def lee_radok_h32_from_force(
    force_N: ArrayLike, dt_s: float, prony: PronySeries, C1_per_sqrt_m: float
) -> NDArray[np.float64]:
    """h^{3/2}(t_n) (m^{3/2}) of the spherical tip: :func:`lee_radok_hm_from_force` with C1."""
    return lee_radok_hm_from_force(force_N, dt_s, prony, C1_per_sqrt_m)


def lee_radok_indentation_m(
    force_N: ArrayLike, dt_s: float, prony: PronySeries, indenter: Indenter | Tip | None = None
) -> NDArray[np.float64]:
    """Indentation h(t_n) (m) of ``indenter`` under a prescribed force: (C int J dP)^(1/m).

    A negative convolution integral (net unloading below zero, outside Lee-Radok) gives 0.
    """
    ind = as_indenter(indenter)
    hm = lee_radok_hm_from_force(force_N, dt_s, prony, ind.constant)
    return np.maximum(hm, 0.0) ** (1.0 / ind.exponent)


def elastic_force_N(
    indentation_m: ArrayLike, youngs_modulus_Pa: float, indenter: Indenter | Tip | None = None
) -> NDArray:
    """Elastic force P (N) of ``indenter`` at indentation h (m); E* = E / (1 - nu^2).

    Paraboloid (Hertz) (4/3) E* sqrt(R) h^{3/2}, cone (Sneddon) (2/pi) tan(alpha) E* h^2,
    flat punch 2 a E* h.  Negative h gives 0 (no contact).
    """
    ind = as_indenter(indenter)
    h = np.clip(np.asarray(indentation_m, dtype=float), 0.0, None)
    e_star = youngs_modulus_Pa / (1.0 - ind.poisson_ratio**2)
    if ind.kind == "paraboloid":
        return 4.0 / 3.0 * e_star * np.sqrt(ind.radius_m) * h**1.5
    if ind.kind == "cone":
        return 2.0 / np.pi * e_star * np.tan(np.radians(ind.half_angle_deg)) * h**2
    return 2.0 * ind.punch_radius_m * e_star * h


def hertz_force_N(indentation_m: ArrayLike, youngs_modulus_Pa: float, tip: Tip) -> NDArray:
    """Classic elastic Hertz: P = (4/3) E / (1 - nu^2) sqrt(R) h^{3/2} (N)."""
    h = np.clip(np.asarray(indentation_m, dtype=float), 0.0, None)
    e_star = youngs_modulus_Pa / (1.0 - tip.poisson_ratio**2)
    return 4.0 / 3.0 * e_star * np.sqrt(tip.radius_m) * h**1.5


def static_indentation_m(
    delta_m: float,
    k_N_per_m: float,
    compliance_per_Pa: float,
    contact_constant: float,
    exponent: float = 1.5,
) -> float:
    """Equilibrium h for base travel delta = P/k + h with h^m = C J P (brentq, m).

    ``contact_constant`` is the indenter's C (m^(m-2); C1 for the spherical tip) and
    ``exponent`` its m (default 3/2, the spherical tip).  Use J = J0 for the relaxed
    (long-hold) state and J = J(0) for the instantaneous response.
    """
    if delta_m <= 0:
        return 0.0

    def residual(h: float) -> float:
        return h**exponent - contact_constant * compliance_per_Pa * k_N_per_m * (delta_m - h)

    return float(brentq(residual, 0.0, delta_m, xtol=1e-30, rtol=1e-15, maxiter=500))
