"""Safety limits on a drive waveform and on a force record.

Before a learned piezo input u (V) is released it must be finite, lie in [v_min_V, v_max_V] and
respect the slew limit |u[i] - u[i-1]| f_s <= max_slew_V_per_s (V/s, f_s the sample rate in Hz);
the force it produces (or is predicted to produce) must stay in (force_min_N, force_max_N]
(N): above force_min_N so that contact is never lost.  :func:`check_limits` and
:func:`check_force_limits` raise :class:`LimitViolation` naming the limit, the offending value
and the first offending sample; the MIIC learner and the z-piezo driver node use them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...errors import NbvsError

__all__ = ["LimitViolation", "Limits", "check_force_limits", "check_limits"]


class LimitViolation(NbvsError, ValueError):
    """A waveform (or a force) violates a safety limit.

    Parameters
    ----------
    limit : str
        Name of the limit, e.g. ``'v_max_V'``, ``'max_slew_V_per_s'``, ``'force_min_N'`` or
        ``'finite'``.
    value : float
        The offending value (V, V/s or N, as the limit).
    bound : float
        The limit's value (same unit; NaN for ``'finite'``).
    index : int or None
        First offending sample.
    message : str
        Human-readable explanation with a remedy.
    """

    def __init__(self, limit: str, value: float, bound: float, index: int | None, message: str):
        super().__init__(message)
        self.limit = limit
        self.value = value
        self.bound = bound
        self.index = index


@dataclass(frozen=True)
class Limits:
    """Safety limits checked before a learned waveform is released.

    ``force_min_N`` is exclusive (the force must stay strictly above it: contact must not be
    lost), ``force_max_N`` inclusive.

    Attributes
    ----------
    v_min_V, v_max_V : float
        Drive voltage range (V), ``v_min_V < v_max_V``.
    max_slew_V_per_s : float
        Largest allowed |du/dt| (V/s), > 0; ``inf`` disables the check.
    force_min_N, force_max_N : float
        Force range (N), ``force_min_N < force_max_N``.
    """

    v_min_V: float = -10.0
    v_max_V: float = 10.0
    max_slew_V_per_s: float = math.inf
    force_min_N: float = 0.0
    force_max_N: float = math.inf

    def __post_init__(self) -> None:
        if not self.v_min_V < self.v_max_V:
            raise ValueError(
                f"v_min_V = {self.v_min_V:g} V must be < v_max_V = {self.v_max_V:g} V; swap them"
            )
        if not self.max_slew_V_per_s > 0:
            raise ValueError(
                f"max_slew_V_per_s = {self.max_slew_V_per_s:g} V/s is out of range (0, inf]; "
                "pass a positive slew limit"
            )
        if not self.force_min_N < self.force_max_N:
            raise ValueError(
                f"force_min_N = {self.force_min_N:g} N must be < force_max_N = "
                f"{self.force_max_N:g} N; swap them"
            )


def _first(mask: NDArray[np.bool_]) -> int:
    return int(np.flatnonzero(mask)[0])


def check_limits(
    u_V: ArrayLike,
    v_min_V: float,
    v_max_V: float,
    max_slew_V_per_s: float,
    sample_rate_Hz: float,
    *,
    periodic: bool = True,
) -> None:
    """Check a drive waveform against the voltage and slew limits.

    Every sample must be finite, within [v_min_V, v_max_V] and every step must satisfy
    |u[i] - u[i-1]| * sample_rate_Hz <= max_slew_V_per_s.  With ``periodic`` (the record is
    played cyclically) the wrap-around step u[0] - u[-1] is checked too and reported at index 0.

    Parameters
    ----------
    u_V : array_like
        Drive samples (V).
    v_min_V, v_max_V : float
        Allowed voltage range (V), both inclusive.
    max_slew_V_per_s : float
        Largest allowed slew rate (V/s); ``inf`` skips the slew check.
    sample_rate_Hz : float
        Sample rate of ``u_V`` (Hz), > 0 when the slew is checked.
    periodic : bool, optional
        Also check the wrap-around step (default True).

    Raises
    ------
    LimitViolation
        On the first violated limit; the message names the limit, the value and the index.
    ValueError
        If ``u_V`` is empty or ``sample_rate_Hz`` is not positive.
    """
    u = np.asarray(u_V, dtype=np.float64).ravel()
    if u.size == 0:
        raise ValueError("u_V is empty; pass the waveform samples in V")
    bad = ~np.isfinite(u)
    if bad.any():
        i = _first(bad)
        raise LimitViolation(
            "finite",
            float(u[i]),
            math.nan,
            i,
            f"u_V[{i}] = {u[i]} V is not finite; the learned input is corrupt, do not play it",
        )
    lo = u < v_min_V
    if lo.any():
        i = _first(lo)
        raise LimitViolation(
            "v_min_V",
            float(u[i]),
            v_min_V,
            i,
            f"u_V[{i}] = {u[i]:.6g} V is below v_min_V = {v_min_V:g} V (min {u.min():.6g} V); "
            "lower the preload/rms of the trajectory or move the contact point",
        )
    hi = u > v_max_V
    if hi.any():
        i = _first(hi)
        raise LimitViolation(
            "v_max_V",
            float(u[i]),
            v_max_V,
            i,
            f"u_V[{i}] = {u[i]:.6g} V exceeds v_max_V = {v_max_V:g} V (max {u.max():.6g} V); "
            "lower the preload/rms of the trajectory or move the contact point",
        )
    if math.isfinite(max_slew_V_per_s) and u.size > 1:
        if not sample_rate_Hz > 0:
            raise ValueError(f"sample_rate_Hz = {sample_rate_Hz:g} Hz must be > 0")
        steps = np.diff(u, prepend=u[-1]) if periodic else np.concatenate(([0.0], np.diff(u)))
        slew = np.abs(steps) * sample_rate_Hz
        fast = slew > max_slew_V_per_s
        if fast.any():
            i = _first(fast)
            raise LimitViolation(
                "max_slew_V_per_s",
                float(slew[i]),
                max_slew_V_per_s,
                i,
                f"slew |u_V[{i}] - u_V[{i - 1 if i else u.size - 1}]| * rate = {slew[i]:.6g} V/s "
                f"exceeds max_slew_V_per_s = {max_slew_V_per_s:g} V/s; lower the trajectory "
                "cutoff/rms or raise the limit",
            )


def check_force_limits(
    force_N: ArrayLike,
    force_min_N: float = 0.0,
    force_max_N: float = math.inf,
    *,
    what: str = "force",
) -> None:
    """Check a force record against ``force_min_N < force_N <= force_max_N`` everywhere.

    Use it on the predicted force of a candidate input
    (:meth:`nbvs_ros.core.control.miic.MIICLearner.predict_output`) before playing it and on every
    measured force record.

    Parameters
    ----------
    force_N : array_like
        Force samples (N).
    force_min_N : float, optional
        Exclusive lower bound (N), default 0 (contact must not be lost).
    force_max_N : float, optional
        Inclusive upper bound (N), default ``inf``.
    what : str, optional
        Label of the record in the message (default ``'force'``).

    Raises
    ------
    LimitViolation
        On the first non-finite or out-of-range sample.
    """
    f = np.asarray(force_N, dtype=np.float64).ravel()
    bad = ~np.isfinite(f)
    if bad.any():
        i = _first(bad)
        raise LimitViolation("finite", float(f[i]), math.nan, i, f"{what}[{i}] is not finite")
    lo = f <= force_min_N
    if lo.any():
        i = _first(lo)
        raise LimitViolation(
            "force_min_N",
            float(f[i]),
            force_min_N,
            i,
            f"{what}[{i}] = {f[i]:.6g} N is not above force_min_N = {force_min_N:g} N (contact "
            "would be lost); raise the preload or lower the rms",
        )
    hi = f > force_max_N
    if hi.any():
        i = _first(hi)
        raise LimitViolation(
            "force_max_N",
            float(f[i]),
            force_max_N,
            i,
            f"{what}[{i}] = {f[i]:.6g} N exceeds force_max_N = {force_max_N:g} N; lower the "
            "preload/rms or raise the limit",
        )
