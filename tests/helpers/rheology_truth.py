"""Closed-form rheology of a Prony creep series, written out independently of nbvs_ros.

J(t) = J0 + sum_i J_i exp(-t/tau_i) (1/Pa, s).  Laplace: Jbar(s) = J0/s + sum J_i/(s + 1/tau_i),
so s Jbar(s) = J*(s) = J0 + sum J_i s tau_i/(1 + s tau_i).  Complex modulus E*(w) = 1/J*(jw)
(E' = Re, E'' = Im, tan delta = E''/E').  The relaxation modulus obeys s Ebar(s) s Jbar(s) = 1,
i.e. Ebar(s) = 1/(s J*(s)); it is inverted here numerically with the fixed Talbot contour
(Abate & Valko 2004), E(0) = 1/J(0) by the initial-value theorem.  Nothing here imports the
project: these are the oracles the JSON/CSV outputs are checked against.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def jstar(J0: float, J: Sequence[float], tau: Sequence[float], s: np.ndarray) -> np.ndarray:
    """J*(s) = J0 + sum J_i s tau_i / (1 + s tau_i) at (complex) s (1/Pa)."""
    s = np.asarray(s, dtype=complex)
    out = np.full(s.shape, J0, dtype=complex)
    for Ji, ti in zip(J, tau, strict=True):
        out = out + Ji * s * ti / (1.0 + s * ti)
    return out


def complex_modulus(
    J0: float, J: Sequence[float], tau: Sequence[float], f_Hz: np.ndarray
) -> np.ndarray:
    """E*(2 pi f) = 1/J*(j 2 pi f) (Pa)."""
    return 1.0 / jstar(J0, J, tau, 2j * np.pi * np.asarray(f_Hz, dtype=float))


def relaxation_modulus(
    J0: float, J: Sequence[float], tau: Sequence[float], t_s: np.ndarray, M: int = 32
) -> np.ndarray:
    """E(t) (Pa): fixed-Talbot inverse Laplace transform of Ebar(s) = 1/(s J*(s))."""
    t = np.asarray(t_s, dtype=float)
    out = np.empty(t.shape)
    k = np.arange(1, M)
    theta = k * np.pi / M
    cot = 1.0 / np.tan(theta)
    sigma = theta + (theta * cot - 1.0) * cot
    for i, ti in enumerate(t.ravel()):
        if ti == 0.0:
            out.flat[i] = 1.0 / (J0 + sum(J))
            continue
        r = 2.0 * M / (5.0 * ti)
        s = r * theta * (cot + 1j)

        def F(z: np.ndarray) -> np.ndarray:
            return 1.0 / (z * jstar(J0, J, tau, z))

        head = 0.5 * np.exp(r * ti) * F(np.array([r + 0j]))[0].real
        body = np.sum((np.exp(ti * s) * F(s) * (1.0 + 1j * sigma)).real)
        out.flat[i] = r / M * (head + body)
    return out


def max_rel_error(got: Sequence[float], want: np.ndarray) -> float:
    """max |got - want| / |want|."""
    g = np.asarray(got, dtype=float)
    w = np.asarray(want, dtype=float)
    return float(np.max(np.abs(g - w) / np.abs(w)))
