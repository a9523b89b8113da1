"""What every probe step shares: its errors, its rig access settings, and the approach rules.

Scalars and arrays in SI units (m, N, N/m); no ROS.  The procedures themselves take the rig
as callables: :func:`~nbvs_ros.core.control.approach.approach`,
:func:`~nbvs_ros.core.control.ramp.sensitivity_ramp` and
:func:`~nbvs_ros.core.control.thermal_tune.thermal_tune`; ``probe_controller`` wires them to
the stage and the rig.

The approach moves the sample toward the tip in steps and reads the lever force
F = K d (d the deflection) after each step.  Lever (stiffness K) and contact (stiffness k_c,
anything from a soft gel to a rigid surface) act as springs in series, so a step s that
presses into the surface raises the force by at most

    dF = K k_c / (K + k_c) s <= K s,

whatever the sample.  Bounding s by the force budget therefore bounds the overshoot
(:func:`next_approach_step_m`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ...errors import NbvsError
from ..model.rig import Sampling

__all__ = [
    "MoveZ",
    "ProbeCancelled",
    "ProbeError",
    "ProbeRig",
    "WithdrawConfig",
    "check_cancelled",
    "contact_point_z_m",
    "contact_threshold_N",
    "mean_and_sem",
    "next_approach_step_m",
    "withdraw_target_z_m",
]

#: Move the stage z to ``z_m`` (m) at most at ``speed_m_per_s`` (m/s); the z reached (m).
MoveZ = Callable[[float, float], float]
#: Longest withdraw (m): a millimetre lowers any sample clear of the tip.
MAX_WITHDRAW_M = 1e-3


class ProbeError(NbvsError, ValueError):
    """A probe step refused or failed: one line naming the problem and the fix."""


class ProbeCancelled(NbvsError, RuntimeError):
    """The step was cancelled (by its client, or because its node is shutting down)."""


@dataclass(frozen=True)
class ProbeRig:
    """How the probe steps read the rig.

    Attributes
    ----------
    sample_rate_Hz : float
        Rate of the short photodiode records of an approach or a ramp (Hz); the rig's rate.
    record_samples : int
        Samples of each such record (one reading = their mean), 200.
    timeout_s : float
        Longest wait for one stage move or record beyond its own travel or record time
        (s), 20 s.
    """

    sample_rate_Hz: float = Sampling().sample_rate_Hz
    record_samples: int = 200
    timeout_s: float = 20.0


@dataclass(frozen=True)
class WithdrawConfig:
    """A withdraw: lower the stage z by ``distance_m`` (2 um) at ``speed_factor`` (10) times
    the approach speed (lifting the tip is always safe)."""

    distance_m: float = 2e-6
    speed_factor: float = 10.0


def withdraw_target_z_m(start_z_m: float, distance_m: float) -> float:
    """Stage z after a withdraw of ``distance_m`` (m) from ``start_z_m`` (m).

    Raises
    ------
    ProbeError
        ``distance_m`` not in (0, :data:`MAX_WITHDRAW_M`] m.
    """
    if not (math.isfinite(distance_m) and 0 < distance_m <= MAX_WITHDRAW_M):
        raise ProbeError(f"withdraw distance_m = {distance_m!r} must lie in (0, 1e-3] m")
    return float(start_z_m - distance_m)


def mean_and_sem(record: ArrayLike) -> tuple[float, float]:
    """Mean of a short record and its standard error s / sqrt(n) (the record's unit).

    Raises
    ------
    ProbeError
        Fewer than 2 samples or non-finite ones.
    """
    v = np.asarray(record, dtype=float)
    if v.ndim != 1 or v.size < 2 or not np.all(np.isfinite(v)):
        raise ProbeError(
            f"a reading needs a 1-D record of >= 2 finite samples, got {v.size}; record again"
        )
    return float(v.mean()), float(v.std(ddof=1) / math.sqrt(v.size))


def check_cancelled(cancelled: Callable[[], bool] | None) -> None:
    """Raise :class:`ProbeCancelled` if ``cancelled()`` says so (None: never)."""
    if cancelled is not None and cancelled():
        raise ProbeCancelled("cancelled")


def _finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise ValueError(f"{name} = {value!r} must be a finite number")


def _positive(name: str, value: float, fix: str) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} = {value!r} must be a finite number > 0; {fix}")


def next_approach_step_m(
    force_N: float,
    setpoint_N: float,
    spring_constant_N_per_m: float,
    in_contact: bool,
    max_step_m: float,
    overshoot_fraction: float = 0.2,
    min_step_m: float = 0.2e-9,
    contact_stiffness_N_per_m: float | None = None,
) -> float:
    """Next approach step toward the surface (m, >= 0) for a force setpoint F_sp.

    Out of contact the step is the free bound

        s_free = min(s_max, (1/2) eps F_sp / K),   eps = ``overshoot_fraction``;

    in contact it closes half of the remaining force gap,

        s = clamp((1/2) (F_sp - F) / k, s_min, s_free),

    with k = K, or the measured contact stiffness k_c = dF/dz of the last steps when it is
    given and positive (a soft sample in series with the lever is far softer than K: steps
    sized by K crawl there, while s_free still bounds every step's force rise by K_true s);

    and it is 0 once F >= F_sp (the setpoint is reached; stop approaching).

    Why the overshoot stays bounded for a true stiffness K_true up to 2 K (nominal K):
    lever and contact are springs in series, so one step s raises the force by at most
    K_true s <= 2 K s.  Out of contact (surface met somewhere inside the step)
    dF <= 2 K (1/2) eps F_sp / K = eps F_sp: first contact lands at most eps F_sp (< F_sp)
    of force, whichever stiffness the sample has.  In contact
    dF <= 2 K (1/2) (F_sp - F) / K = F_sp - F: the step cannot pass the setpoint (only the
    s_min floor can, by at most K_true s_min), and the bound s_free keeps every step within
    eps F_sp.  The factor 1/2 is what buys the 2x tolerance on K.

    Parameters
    ----------
    force_N : float
        Current lever force F (N), positive = pushing on the surface.
    setpoint_N : float
        Target force F_sp (N), > 0.
    spring_constant_N_per_m : float
        Nominal lever stiffness K (N/m), > 0.
    in_contact : bool
        Whether the tip touches the surface (e.g. F above :func:`contact_threshold_N`).
    max_step_m : float
        Largest step the stage may take (m), > 0.
    overshoot_fraction : float, optional
        eps in (0, 1], the tolerated force overshoot as a fraction of F_sp.  Default 0.2.
    min_step_m : float, optional
        Smallest useful in-contact step s_min (m), >= 0 (stage resolution).  Default 0.2 nm.
    contact_stiffness_N_per_m : float or None, optional
        Measured dF/dz of the last in-contact steps (N/m); None or <= 0: use K.  Hertz
        contact stiffens with load, so k_c from the last step underestimates the next one
        by less than the factor 2 the halving tolerates.

    Returns
    -------
    float
        Step (m), >= 0, positive = toward the surface.

    Raises
    ------
    ValueError
        Non-finite force, non-positive setpoint / stiffness / max step, eps outside (0, 1],
        negative min step.
    """
    _finite("force_N", force_N)
    _positive("setpoint_N", setpoint_N, "give the target force in N")
    _positive("spring_constant_N_per_m", spring_constant_N_per_m, "give the lever stiffness")
    _positive("max_step_m", max_step_m, "give the largest stage step in m")
    if not (math.isfinite(overshoot_fraction) and 0 < overshoot_fraction <= 1):
        raise ValueError(f"overshoot_fraction = {overshoot_fraction!r} must be in (0, 1]")
    if not (math.isfinite(min_step_m) and min_step_m >= 0):
        raise ValueError(f"min_step_m = {min_step_m!r} must be a finite number >= 0")
    k = spring_constant_N_per_m
    bound = min(max_step_m, 0.5 * overshoot_fraction * setpoint_N / k)
    if not in_contact:
        return float(bound)
    if force_N >= setpoint_N:
        return 0.0
    kc = contact_stiffness_N_per_m
    if kc is not None and math.isfinite(kc) and kc > 0:
        k = kc
    step = 0.5 * (setpoint_N - force_N) / k
    return float(min(max(step, min_step_m), bound))


def contact_threshold_N(noise_N: float, setpoint_N: float) -> float:
    """Force above which the tip counts as in contact: max(5 sigma_F, 0.05 F_sp).

    Five noise standard deviations keep false contacts rare (one-sided Gaussian tail
    2.9e-7 per reading); 5 % of the setpoint keeps a very quiet lever from triggering on
    drift or van der Waals pull.

    Parameters
    ----------
    noise_N : float
        Standard deviation of a force reading out of contact (N), >= 0.
    setpoint_N : float
        Target force (N), > 0.

    Returns
    -------
    float
        Threshold (N).
    """
    if not (math.isfinite(noise_N) and noise_N >= 0):
        raise ValueError(f"noise_N = {noise_N!r} must be a finite number >= 0")
    _positive("setpoint_N", setpoint_N, "give the target force in N")
    return float(max(5.0 * noise_N, 0.05 * setpoint_N))


def contact_point_z_m(z_m: ArrayLike, force_N: ArrayLike, threshold_N: float) -> float:
    """Stage position where the in-contact force line extrapolates to zero force.

    The in-contact points are those from the first reading with F >= threshold on that have
    F >= threshold; a least-squares line F = a + b z through them crosses F = 0 at
    z_0 = -a / b (linear contact: the lever-sample series stiffness b).  Fallback, when fewer
    than 2 points are in contact or the line does not rise: the z of the last free point
    (F < threshold) before contact, else the first z.

    Parameters
    ----------
    z_m : array_like
        Stage positions of the approach readings (m), in approach order.
    force_N : array_like
        Lever force at each position (N).
    threshold_N : float
        Contact threshold (N), > 0 (e.g. :func:`contact_threshold_N`).

    Returns
    -------
    float
        Contact point z_0 (m).

    Raises
    ------
    ValueError
        Empty or mismatched arrays, NaN/inf, non-positive threshold.
    """
    z = np.asarray(z_m, dtype=float)
    f = np.asarray(force_N, dtype=float)
    if z.ndim != 1 or z.shape != f.shape or z.size == 0:
        raise ValueError(
            f"z_m ({z.size}) and force_N ({f.size}) must be non-empty 1-D arrays of equal length"
        )
    if not (np.all(np.isfinite(z)) and np.all(np.isfinite(f))):
        raise ValueError("z_m or force_N contains NaN or inf; drop those readings")
    _positive("threshold_N", threshold_N, "use contact_threshold_N(noise, setpoint)")
    above = f >= threshold_N
    if not np.any(above):
        return float(z[-1])
    first = int(np.argmax(above))
    fallback = float(z[first - 1]) if first > 0 else float(z[0])
    idx = first + np.flatnonzero(above[first:])
    if idx.size < 2 or np.ptp(z[idx]) == 0:
        return fallback
    b, a = np.polyfit(z[idx], f[idx], 1)
    if not b > 0:
        return fallback
    return float(-a / b)
