"""The sensitivity ramp: a quasi-static force-distance ramp on the hard reference, its InvOLS.

No ROS: the rig comes in as ``move_z(z_m, speed_m_per_s) -> z_m`` (the stage) and
``read_deflection_V(label) -> (mean_V, sem_V)`` (one short photodiode reading).

The ramp starts ``start_above_m`` off the contact point an approach found, steps the stage z
up in ``points`` even steps planned to reach ``max_force_N`` with 50 % margin (a lever
softer than believed), stops as soon as the measured force K_t C_t (V - V_free) reaches
``max_force_N``, and goes back to its start.  The InvOLS C_t comes from a line fit of the
contact part (:func:`~nbvs_ros.core.calibration.sensitivity.fit_force_curve`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ..calibration.sensitivity import InvolsFit, SensitivityFitError, fit_force_curve
from .approach import ApproachConfig
from .probe import MoveZ, ProbeError, check_cancelled

__all__ = [
    "RampConfig",
    "RampPoint",
    "RampResult",
    "ReadVolts",
    "check_ramp_start",
    "sensitivity_ramp",
]

#: One short photodiode reading, labelled (e.g. ``ramp-3``): (mean V, its standard error V).
ReadVolts = Callable[[str], tuple[float, float]]
#: Allowed number of ramp points.
POINTS_RANGE = (8, 10_000)
#: The planned travel reaches the force asked for on a lever this much softer than believed.
TRAVEL_MARGIN = 1.5


@dataclass(frozen=True)
class RampConfig:
    """Settings of a sensitivity ramp (SI); invalid ones are refused on construction.

    Attributes
    ----------
    max_force_N : float
        Highest force of the ramp (N), 15 nN; at most ``force_limit_N``.
    points : int
        Planned points, 40, in [8, 10000].
    start_above_m : float
        The ramp starts this far off the contact point, in its free part (m), 40 nm.
    speed_m_per_s : float
        Fastest z speed (m/s): the approach's.
    force_limit_N : float
        No probe step presses harder (N): the approach's.

    Raises
    ------
    ProbeError
        A non-finite or non-positive force, a force above the limit, points out of range.
    """

    max_force_N: float = 15e-9
    points: int = 40
    start_above_m: float = 40e-9
    speed_m_per_s: float = ApproachConfig.speed_m_per_s
    force_limit_N: float = ApproachConfig.force_limit_N

    def __post_init__(self) -> None:
        f, limit = self.max_force_N, self.force_limit_N
        if not (math.isfinite(f) and f > 0):
            raise ProbeError(f"calibrate_sensitivity max_force_n = {f!r} must be > 0")
        if f > limit:
            raise ProbeError(
                f"a ramp to {f:.3g} N would exceed the force limit force_limit_n = "
                f"{limit:.3g} N; ask for at most {limit:.3g} N"
            )
        lo, hi = POINTS_RANGE
        if not lo <= self.points <= hi:
            raise ProbeError(
                f"calibrate_sensitivity points = {self.points} must lie in [{lo}, {hi}]"
            )
        for name, v in (("start_above_m", self.start_above_m), ("speed", self.speed_m_per_s)):
            if not (math.isfinite(v) and v > 0):
                raise ProbeError(f"calibrate_sensitivity {name} = {v!r} must be finite and > 0")

    def with_goal(self, max_force_N: float = 0.0, points: int = 0) -> RampConfig:
        """This config with a goal's values (0 = keep this one's); refused as on construction."""
        return replace(
            self, max_force_N=max_force_N or self.max_force_N, points=points or self.points
        )


@dataclass(frozen=True)
class RampPoint:
    """One ramp point: its number (1-based) of ``points``, stage z (m), mean photodiode (V)."""

    point: int
    points: int
    z_m: float
    photodiode_V: float


@dataclass(frozen=True)
class RampResult:
    """The ramp's points and its fit (None when the fit failed: ``fit_problem`` says why)."""

    z_m: NDArray[np.float64]
    photodiode_V: NDArray[np.float64]
    sem_V: NDArray[np.float64]
    fit: InvolsFit | None
    fit_problem: str = ""

    def require_fit(self) -> InvolsFit:
        """The fit, or :class:`ProbeError` naming why there is none."""
        if self.fit is None:
            raise ProbeError(f"sensitivity fit of the force curve failed: {self.fit_problem}")
        return self.fit


def check_ramp_start(surface: str, contact_z_m: float | None) -> float:
    """The contact point a ramp starts from; :class:`ProbeError` if it cannot start here.

    Parameters
    ----------
    surface : str
        The surface under the tip ("" = unknown).
    contact_z_m : float or None
        The contact point an approach found on it (m), None: no approach yet.
    """
    if surface != "hard":
        raise ProbeError(
            f"the tip is over the {surface or 'unknown'} surface: a sensitivity ramp "
            "needs the hard reference (select_surface hard, approach, then calibrate)"
        )
    if contact_z_m is None:
        raise ProbeError(
            "no contact point known on the hard reference: run /nbvs/approach on it first"
        )
    return float(contact_z_m)


def sensitivity_ramp(
    move_z: MoveZ,
    read_deflection_V: ReadVolts,
    calibration: tuple[float, float],
    contact_z_m: float | None,
    config: RampConfig | None = None,
    *,
    surface: str = "hard",
    feedback: Callable[[RampPoint], None] | None = None,
    cancelled: Callable[[], bool] | None = None,
) -> RampResult:
    """Ramp the stage z across the contact point of the hard reference; fit its InvOLS.

    Parameters
    ----------
    move_z : callable
        ``move_z(z_m, speed_m_per_s) -> z_m``: the stage move (m, m/s), returns the z reached.
    read_deflection_V : callable
        ``read_deflection_V(label) -> (mean_V, sem_V)``: one photodiode reading (V).
    calibration : tuple of float
        (K_t in N/m, C_t in m/V) held now: they turn volts into the force that ends the ramp.
    contact_z_m : float or None
        Contact point of the last approach on this surface (m); None: refused.
    config : RampConfig, optional
        Settings; default ``RampConfig()``.
    surface : str, optional
        The surface under the tip; anything but "hard" is refused.
    feedback : callable, optional
        Called with a :class:`RampPoint` after every point.
    cancelled : callable, optional
        Polled before every point; True raises
        :class:`~nbvs_ros.core.control.probe.ProbeCancelled`.

    Returns
    -------
    RampResult
        The points (z in m, V, sem in V) and the fit; the stage is back at the ramp's start.

    Raises
    ------
    ProbeError
        Not on the hard reference, no contact point, a bad calibration.
    """
    cfg = config or RampConfig()
    zc = check_ramp_start(surface, contact_z_m)
    K, C = calibration
    if not all(math.isfinite(x) and x > 0 for x in (K, C)):
        raise ProbeError(
            f"calibration K_t = {K!r} N/m, C_t = {C!r} m/V must be finite and > 0; set the "
            "deflection_sensor's spring_constant_n_per_m and sensitivity_m_per_v"
        )
    start = zc - cfg.start_above_m
    plan = np.linspace(start, zc + TRAVEL_MARGIN * cfg.max_force_N / K, cfg.points)
    move_z(start, cfg.speed_m_per_s)
    zs: list[float] = []
    means: list[float] = []
    sems: list[float] = []
    for i, target in enumerate(plan):
        check_cancelled(cancelled)
        zs.append(move_z(float(target), cfg.speed_m_per_s))
        mean_V, sem_V = read_deflection_V(f"ramp-{i}")
        means.append(mean_V)
        sems.append(sem_V)
        if feedback is not None:
            feedback(RampPoint(i + 1, cfg.points, zs[-1], mean_V))
        if K * C * (mean_V - means[0]) >= cfg.max_force_N:
            break
    move_z(start, cfg.speed_m_per_s)
    z, v, s = np.array(zs), np.array(means), np.array(sems)
    try:
        return RampResult(z, v, s, fit_force_curve(z, v, s))
    except SensitivityFitError as exc:
        return RampResult(z, v, s, None, str(exc))
