"""Viscoelastic Hertz (Lee-Radok) contact of a spherical tip, in recursive Prony form.

Lee-Radok (paper Eq. 8-9 in the time domain):

    h^{3/2}(t) = C1 * integral_0^t J(t - s) dP(s),      C1 = 3 (1 - nu^2) / (4 sqrt(R))

with J(t) = J0 + sum_i J_i exp(-t/tau_i) (Eq. 10).  Writing q_i(t) = int exp(-(t-s)/tau_i) dP(s)
gives h^{3/2} = C1 (J0 P + sum_i J_i q_i), and for P linear over a step dt (slope dP/dt)

    q_i <- a_i q_i + b_i dP,     a_i = exp(-dt/tau_i),   b_i = (tau_i/dt) (1 - a_i),

which is exact for piecewise-linear P.  Eliminating the new q_i:

    h^{3/2} = C1 (A P + B),  A = J0 + sum_i J_i b_i  (between J(0) and J0, > 0),
                             B = sum_i J_i (a_i q_i - b_i P_prev)  (load history).

In the displacement-driven plant, delta = d + h and P = k d, so with s = sqrt(h):
s^3 + C1 A k s^2 - C1 (A k delta + B) = 0, increasing and convex in s >= 0, hence a unique
positive root when A k delta + B > 0 (Newton in :mod:`._kernels`).

Limitation: Lee-Radok assumes a non-decreasing contact area.  The plant applies the formula
for any load history and treats "no positive root" or "root deeper than delta" as loss of
contact (P = d = h = 0), which is only a heuristic for retraction; the measurement keeps the
tip loaded (preload >= 5x rms) so it never leaves this regime.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from ._kernels import lee_radok_force_block
from .prony import PronySeries
from .rig import Tip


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


def lee_radok_h32_from_force(
    force_N: ArrayLike, dt_s: float, prony: PronySeries, C1_per_sqrt_m: float
) -> NDArray[np.float64]:
    """h^{3/2}(t_n) (m^{3/2}) for a prescribed force P(t_n), linear between samples, P(0-) = 0.

    Force-driven Lee-Radok (Eq. 9-10), exact for piecewise-linear P; pass a finer grid to
    model faster loads.  A jump P(0) != 0 at the first sample is treated as a ramp from 0
    over the interval before it.
    """
    P = np.ascontiguousarray(force_N, dtype=float)
    if P.ndim != 1 or not np.all(np.isfinite(P)):
        raise ValueError("force_N must be a finite 1-D array of newtons")
    a, b, _ = prony_step_coefficients(prony, dt_s)
    J = np.ascontiguousarray(prony.J_per_Pa, dtype=float)
    q = np.zeros(J.size)
    out = np.empty_like(P)
    lee_radok_force_block(P, J, a, b, float(prony.J0_per_Pa), q, 0.0, out)
    return C1_per_sqrt_m * out


def hertz_force_N(indentation_m: ArrayLike, youngs_modulus_Pa: float, tip: Tip) -> NDArray:
    """Classic elastic Hertz: P = (4/3) E / (1 - nu^2) sqrt(R) h^{3/2} (N)."""
    h = np.clip(np.asarray(indentation_m, dtype=float), 0.0, None)
    e_star = youngs_modulus_Pa / (1.0 - tip.poisson_ratio**2)
    return 4.0 / 3.0 * e_star * np.sqrt(tip.radius_m) * h**1.5


def static_indentation_m(
    delta_m: float, k_N_per_m: float, compliance_per_Pa: float, C1_per_sqrt_m: float
) -> float:
    """Equilibrium h for base travel delta = P/k + h with h^{3/2} = C1 J P (brentq, m).

    Use J = J0 for the relaxed (long-hold) state and J = J(0) for the instantaneous response.
    """
    if delta_m <= 0:
        return 0.0

    def residual(h: float) -> float:
        return h**1.5 - C1_per_sqrt_m * compliance_per_Pa * k_N_per_m * (delta_m - h)

    return float(brentq(residual, 0.0, delta_m, xtol=1e-30, rtol=1e-15, maxiter=500))
