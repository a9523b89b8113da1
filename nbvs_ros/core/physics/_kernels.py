"""Compiled per-sample loops of the simulated plant (numba ``@njit(cache=True)``).

Why numba: the plant is a stiff chain of tiny state updates (play operators, a 2x2 ZOH step
per z mode, a Prony recursion and a scalar Newton solve per internal substep).  A pure Python
loop costs ~1.2 us per substep, i.e. only about 2x real time at 50 kHz with M = 8 internal
substeps; vectorising across time is impossible because every step depends on the previous
one.  numba ships binary wheels on PyPI (no compiler needed at install time) and compiles this
module once per machine (``cache=True`` keeps the machine code in ``__pycache__``), giving
>20x real time.  Everything here is plain scalar loops over float64 arrays so that the code
reads like the equations in :mod:`nbvs_ros.core.physics.plant`.

All state lives in caller-owned arrays that are updated in place, which is what makes block
streaming bit-identical to a single call.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Indices into the scalar state vector ``st`` of :func:`plant_block`.
ST_Z = 0  # piezo displacement z_p at the last substep (m)
ST_D = 1  # cantilever deflection d (m)
ST_P = 2  # contact force P = k d (N)
ST_H = 3  # indentation h (m)
ST_S = 4  # sqrt(h), Newton warm start of the paraboloid (m^1/2; 0 for the other indenters)
N_ST = 5


@njit(cache=True)
def play_update(u: float, thresholds: np.ndarray, weights: np.ndarray, y: np.ndarray) -> float:
    """One Prandtl-Ishlinskii step: y_r <- max(u - r, min(u + r, y_r)); return sum w_r y_r."""
    out = 0.0
    for j in range(thresholds.size):
        r = thresholds[j]
        yj = y[j]
        if yj > u + r:
            yj = u + r
        if yj < u - r:
            yj = u - r
        y[j] = yj
        out += weights[j] * yj
    return out


@njit(cache=True)
def pi_block(
    u: np.ndarray, thresholds: np.ndarray, weights: np.ndarray, y: np.ndarray, out: np.ndarray
) -> None:
    """Apply the Prandtl-Ishlinskii operator sample by sample (state ``y`` updated in place)."""
    for k in range(u.size):
        out[k] = play_update(u[k], thresholds, weights, y)


@njit(cache=True)
def hertz_sqrt_root(c: float, e: float, s_guess: float) -> float:
    """Unique positive root s of f(s) = s^3 + c s^2 - e (c > 0, e > 0) by Newton's method.

    f is increasing and convex on s >= 0, so Newton started at or right of the root converges
    monotonically from above; a start left of the root is moved right of it by one Newton step.
    ``s_guess`` (the previous substep's root) is the warm start; s_guess <= 0 starts from the
    upper bound min(e^(1/3), sqrt(e / c)).
    """
    s = s_guess
    if s <= 0.0:
        s = min(e ** (1.0 / 3.0), np.sqrt(e / c))
    for _ in range(60):
        f = (s + c) * s * s - e
        fp = (3.0 * s + 2.0 * c) * s
        if fp <= 0.0:
            s = min(e ** (1.0 / 3.0), np.sqrt(e / c))
            continue
        step = f / fp
        s_new = s - step
        if s_new <= 0.0:
            s_new = 0.5 * s
        # quadratic convergence: relative error after this step ~ (step / s)^2 <= 1e-16
        if abs(step) <= 1e-8 * s:
            return s_new
        s = s_new
    return s


@njit(cache=True)
def contact_root(exponent: float, c: float, e: float, s_guess: float) -> tuple[float, float]:
    """(h, s): the unique positive root h of h^m + c h - e = 0 (c > 0, e > 0), m = ``exponent``.

    m = 3/2 (paraboloid): Newton on s = sqrt(h), s^3 + c s^2 - e = 0 (:func:`hertz_sqrt_root`,
    warm-started at ``s_guess``; returns s for the next call).  m = 2 (cone): the quadratic's
    root h = 2 e / (c + sqrt(c^2 + 4 e)), free of cancellation.  m = 1 (flat punch):
    h = e / (1 + c).  For m != 3/2 the returned s is 0 (no warm start needed).
    """
    if exponent == 1.5:
        s = hertz_sqrt_root(c, e, s_guess)
        return s * s, s
    if exponent == 2.0:
        return 2.0 * e / (c + np.sqrt(c * c + 4.0 * e)), 0.0
    return e / (1.0 + c), 0.0


@njit(cache=True)
def lee_radok_force_block(
    P: np.ndarray,
    J: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    J0: float,
    q: np.ndarray,
    P_prev: float,
    out_h32: np.ndarray,
) -> float:
    """Force-driven Lee-Radok recursion for P piecewise linear between samples (Eq. 9-10).

    h^m_n / C = J0 P_n + sum_i J_i q_i,n with q_i,n = a_i q_i,n-1 + b_i (P_n - P_n-1), for any
    indenter (m, C).  Writes the convolution integral h^m/C = int J dP (m^2) to ``out_h32``;
    returns the last force so calls can be chained.
    """
    for n in range(P.size):
        dP = P[n] - P_prev
        acc = J0 * P[n]
        for i in range(J.size):
            q[i] = a[i] * q[i] + b[i] * dP
            acc += J[i] * q[i]
        out_h32[n] = acc
        P_prev = P[n]
    return P_prev


@njit(cache=True)
def plant_block(
    u: np.ndarray,
    thresholds: np.ndarray,
    weights: np.ndarray,
    play_y: np.ndarray,
    Ad: np.ndarray,
    Bd: np.ndarray,
    x: np.ndarray,
    n_sub: int,
    hard: bool,
    hard_compliance_m_per_N: float,
    surface_m: float,
    k_N_per_m: float,
    C: float,
    exponent: float,
    J: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    A_eff: float,
    q: np.ndarray,
    st: np.ndarray,
    z_out: np.ndarray,
    d_out: np.ndarray,
    P_out: np.ndarray,
    h_out: np.ndarray,
) -> None:
    """Run the plant over one block of drive samples (all state arrays updated in place).

    Per sample k: the outputs are the state at t_k (before u[k] acts; a DAQ samples the
    photodiode as it updates the DAC), then u[k] goes through the play operators and is held
    for ``n_sub`` exact-ZOH substeps of the modal z dynamics (``Ad`` (m, 2, 2), ``Bd`` (m, 2),
    z_p = sum of the first state of every mode).  At every substep the contact is solved:
    hard: d = max(delta, 0); soft: delta = d + h, P = k d and the Lee-Radok recursion
    h^m = C (A_eff P + B), B = sum_i J_i (a_i q_i - b_i P_prev) of the indenter (exponent m,
    contact constant C; C = C1 for the spherical tip), i.e.
    h^m + C A_eff k h - C (A_eff k delta + B) = 0 (unique positive root, :func:`contact_root`;
    for m = 3/2 Newton on s = sqrt(h), s^3 + C1 A_eff k s^2 - C1 (A_eff k delta + B) = 0).
    No root, or a root deeper than delta (P < 0), means the tip has left the surface:
    P = d = h = 0 (the Prony memory keeps evolving with the load history).
    """
    n_modes = Ad.shape[0]
    n_j = J.size
    c = C * A_eff * k_N_per_m
    r = np.empty(n_j)  # a_i q_i - b_i P_prev: the part of the new q_i known before solving
    z = st[ST_Z]
    d = st[ST_D]
    P = st[ST_P]
    h = st[ST_H]
    s = st[ST_S]
    for kk in range(u.size):
        z_out[kk] = z
        d_out[kk] = d
        P_out[kk] = P
        h_out[kk] = h
        v = play_update(u[kk], thresholds, weights, play_y)
        for _ in range(n_sub):
            z = 0.0
            for m in range(n_modes):
                x0 = x[m, 0]
                x1 = x[m, 1]
                x[m, 0] = Ad[m, 0, 0] * x0 + Ad[m, 0, 1] * x1 + Bd[m, 0] * v
                x[m, 1] = Ad[m, 1, 0] * x0 + Ad[m, 1, 1] * x1 + Bd[m, 1] * v
                z += x[m, 0]
            delta = z - surface_m
            if hard:
                d = delta / (1.0 + k_N_per_m * hard_compliance_m_per_N) if delta > 0.0 else 0.0
                P = k_N_per_m * d
                h = hard_compliance_m_per_N * P
                continue
            B = 0.0
            for i in range(n_j):
                r[i] = a[i] * q[i] - b[i] * P
                B += J[i] * r[i]
            e = C * (A_eff * k_N_per_m * delta + B)
            d = 0.0
            h = 0.0
            if delta > 0.0 and e > 0.0:
                h, s = contact_root(exponent, c, e, s)
                if h < delta:
                    d = delta - h
                else:
                    h = 0.0
            if d == 0.0:
                s = 0.0
            P = k_N_per_m * d
            for i in range(n_j):
                q[i] = r[i] + b[i] * P
    st[ST_Z] = z
    st[ST_D] = d
    st[ST_P] = P
    st[ST_H] = h
    st[ST_S] = s
