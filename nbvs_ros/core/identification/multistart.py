"""The Prony fit's multi-start least squares, with a bounded memo of its runs.

:func:`best_run` runs ``scipy.optimize.least_squares`` (trf, bounded) from each start and keeps
the lowest cost.  A run is a deterministic function of its problem (the weighted points, the
part set, J0 in or out, the log-tau bounds) and its start, and one analysis repeats runs: the
BIC search refits the adaptive weighting's final points at that weighting's order from the
same cold starts, and the paper method's fit at the joint fit's order repeats the joint fit's
weighting passes when that order is the highest one.  A repeated run is looked up instead
(one analysis of the paper's record: 40 runs instead of 75), with the same result bit for bit.

Thread-safe (Dask workers run analyses in threads); the least recently used entries go first.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["RUNS", "LsqRun", "RunMemo", "best_run", "problem_key"]


@dataclass(frozen=True)
class LsqRun:
    """What the fit keeps of one run: the solution (log tau, read-only), its cost, success."""

    x: NDArray[np.float64]
    cost: float
    success: bool


def problem_key(*parts: object) -> bytes:
    """A digest of arrays (dtype, shape and bytes) and plain values, in order."""
    h = hashlib.blake2b(digest_size=20)
    for p in parts:
        if isinstance(p, np.ndarray):
            a = np.ascontiguousarray(p)
            h.update(f"{a.dtype.str}{a.shape}".encode())
            h.update(a.tobytes())
        else:
            h.update(repr(p).encode())
        h.update(b"|")
    return h.digest()


class RunMemo:
    """At most ``size`` runs by key, least recently used dropped first."""

    def __init__(self, size: int = 512) -> None:
        if size < 1:
            raise ValueError(f"size = {size!r} must be >= 1")
        self.size = size
        self._runs: OrderedDict[bytes, LsqRun] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: bytes) -> LsqRun | None:
        with self._lock:
            run = self._runs.get(key)
            if run is not None:
                self._runs.move_to_end(key)
            return run

    def put(self, key: bytes, x: NDArray[np.float64], cost: float, success: bool) -> LsqRun:
        """Store a run (``x`` copied, read-only) and return it."""
        x = np.array(x, dtype=np.float64)
        x.flags.writeable = False
        run = LsqRun(x, float(cost), bool(success))
        with self._lock:
            self._runs[key] = run
            self._runs.move_to_end(key)
            while len(self._runs) > self.size:
                self._runs.popitem(last=False)
        return run

    def __len__(self) -> int:
        with self._lock:
            return len(self._runs)

    def clear(self) -> None:
        with self._lock:
            self._runs.clear()


#: The memo of :func:`best_run` (the Prony fit's runs).
RUNS = RunMemo()


def best_run(
    residual: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    jac: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    starts: Sequence[NDArray[np.float64]],
    bounds: tuple[float, float],
    key: bytes,
    memo: RunMemo = RUNS,
) -> LsqRun | None:
    """The lowest-cost of the bounded least-squares runs from ``starts`` (None: all failed).

    Parameters
    ----------
    residual, jac : callable
        The residual vector r(x) and its Jacobian dr/dx.
    starts : sequence of ndarray
        Start points, each inside ``bounds``.
    bounds : (float, float)
        Lower and upper bound of every x_i.
    key : bytes
        :func:`problem_key` of everything ``residual`` and ``jac`` depend on; a run is
        memoized under it and its start's bytes.  It must be complete: a key two different
        problems share hands one of them the other's runs.
    memo : RunMemo, optional
        Where repeated runs are looked up, :data:`RUNS` by default.
    """
    # scipy.optimize: 0.6 s of CPU that every CLI parser and node start would pay otherwise
    from scipy.optimize import least_squares  # noqa: PLC0415

    lo, hi = bounds
    best: LsqRun | None = None
    for x0 in starts:
        k = key + np.ascontiguousarray(x0, dtype=np.float64).tobytes()
        run = memo.get(k)
        if run is None:
            try:
                res = least_squares(
                    residual,
                    x0,
                    jac=jac,
                    bounds=(np.full(x0.size, lo), np.full(x0.size, hi)),
                    method="trf",
                    x_scale=1.0,
                    xtol=1e-13,
                    ftol=1e-14,
                    gtol=1e-14,
                    max_nfev=400,
                )
            except (np.linalg.LinAlgError, ValueError):
                continue
            run = memo.put(k, res.x, res.cost, res.success)
        if best is None or run.cost < best.cost:
            best = run
    return best
