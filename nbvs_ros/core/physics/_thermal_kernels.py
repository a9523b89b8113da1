"""Compiled recursion of the exactly discretised thermal SHO (numba ``@njit(cache=True)``).

Kept apart from :mod:`nbvs_ros.core.physics._kernels` (the plant's loops) so that the two compile
and
cache independently.  The recursion x_{k+1} = Phi x_k + w_k of a 2-state linear system cannot
be vectorised across time; in numba a 1e6-sample record takes a few milliseconds.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def sho_state_recursion(phi: np.ndarray, w: np.ndarray, x0: np.ndarray, out: np.ndarray) -> None:
    """First state component of x_{k+1} = Phi x_k + w_k, x_0 = ``x0``: out[k] = x_k[0].

    ``phi`` is 2x2, ``w`` is (n, 2) (only rows 0..n-2 are used), ``out`` has n elements.
    """
    p00 = phi[0, 0]
    p01 = phi[0, 1]
    p10 = phi[1, 0]
    p11 = phi[1, 1]
    a = x0[0]
    b = x0[1]
    n = out.size
    for k in range(n):
        out[k] = a
        if k + 1 < n:
            a_new = p00 * a + p01 * b + w[k, 0]
            b = p10 * a + p11 * b + w[k, 1]
            a = a_new
