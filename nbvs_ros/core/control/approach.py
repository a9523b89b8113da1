"""The approach: raise the sample toward the tip in bounded steps until the force is the setpoint.

No ROS: the rig comes in as two callables, ``move_z(z_m, speed_m_per_s) -> z_m`` (the stage)
and ``read_force(label) -> (force_N, stderr_N)`` (one short deflection reading as lever
force K_t C_t V, absolute: the approach zeroes it on its first reading, the free lever).

After each step the force is read; the step rule
(:func:`~nbvs_ros.core.control.probe.next_approach_step_m`) keeps the overshoot within
``overshoot_fraction`` of the setpoint whatever the sample's stiffness; the contact point is
where the early contact part of the force line crosses zero
(:func:`~nbvs_ros.core.control.probe.contact_point_z_m`).  No contact within
``max_travel_m`` moves the stage back to where it started and fails.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from .probe import (
    MoveZ,
    ProbeError,
    check_cancelled,
    contact_point_z_m,
    contact_threshold_N,
    next_approach_step_m,
)
from .trajectory import DEFAULT_PRELOAD_N

__all__ = [
    "ApproachConfig",
    "ApproachFeedback",
    "ApproachResult",
    "ReadForce",
    "approach",
]

#: One short deflection reading, labelled (e.g. ``approach-3``): (lever force N, its stderr N).
ReadForce = Callable[[str], tuple[float, float]]
#: Longest approach travel (m).
MAX_TRAVEL_M = 1e-3
#: The contact point is fitted to the loading below this fraction of the setpoint (a Hertz
#: contact's force curve bends up: a line through all of it meets zero too late).
EARLY_FRACTION = 0.3


def _positive(what: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ProbeError(f"approach {what} = {value!r} must be finite and > 0")


@dataclass(frozen=True)
class ApproachConfig:
    """Settings of an approach (SI); invalid ones are refused on construction.

    Attributes
    ----------
    setpoint_N : float
        Force at which the approach stops (N): the trajectory's default preload, 3 nN.
    speed_m_per_s : float
        Fastest z speed (m/s), 2 um/s (a sensitivity ramp moves at it too).
    max_step_m : float
        Largest z step (m), 10 nm.
    overshoot_fraction : float
        Largest force overshoot as a fraction of the setpoint, 0.2.
    max_travel_m : float
        z travel after which an approach without contact fails (m), 3 um; at most 1 mm.
    force_limit_N : float
        No probe step presses harder (N), 50 nN: a setpoint above it is refused.

    Raises
    ------
    ProbeError
        A non-finite or non-positive value, travel above 1 mm, a setpoint above the limit.
    """

    setpoint_N: float = DEFAULT_PRELOAD_N
    speed_m_per_s: float = 2e-6
    max_step_m: float = 10e-9
    overshoot_fraction: float = 0.2
    max_travel_m: float = 3e-6
    force_limit_N: float = 50e-9

    def __post_init__(self) -> None:
        _positive("setpoint_n", self.setpoint_N)
        _positive("max_speed_m_per_s", self.speed_m_per_s)
        _positive("max_step_m", self.max_step_m)
        _positive("force_limit_n", self.force_limit_N)
        if self.setpoint_N > self.force_limit_N:  # it would press the tip that hard
            raise ProbeError(
                f"approach setpoint_n = {self.setpoint_N:.3g} N exceeds the force limit "
                f"force_limit_n = {self.force_limit_N:.3g} N; ask for at most that"
            )
        if not (math.isfinite(self.max_travel_m) and 0 < self.max_travel_m <= MAX_TRAVEL_M):
            raise ProbeError(
                f"approach max_travel_m = {self.max_travel_m!r} must lie in (0, 1e-3] m"
            )
        if not (math.isfinite(self.overshoot_fraction) and 0 < self.overshoot_fraction <= 1):
            raise ProbeError(
                f"approach overshoot_fraction = {self.overshoot_fraction!r} must lie in (0, 1]"
            )

    def with_goal(
        self, setpoint_N: float = 0.0, max_speed_m_per_s: float = 0.0, max_travel_m: float = 0.0
    ) -> ApproachConfig:
        """This config with a goal's values (0 = keep this one's); a goal can only lower the
        speed.  Refused (:class:`ProbeError`) as on construction."""
        # min(nan, v) is nan: a NaN speed is refused, not replaced
        speed = min(max_speed_m_per_s or math.inf, self.speed_m_per_s)
        return replace(
            self,
            setpoint_N=setpoint_N or self.setpoint_N,
            speed_m_per_s=speed,
            max_travel_m=max_travel_m or self.max_travel_m,
        )


@dataclass(frozen=True)
class ApproachFeedback:
    """One approach step: stage z (m), force (N), fraction of the travel, in contact."""

    z_m: float
    force_N: float
    fraction_of_travel: float
    in_contact: bool


@dataclass(frozen=True)
class ApproachResult:
    """Where the approach found the surface and where it stopped (m, N)."""

    contact_z_m: float
    final_z_m: float
    final_force_N: float
    setpoint_N: float
    steps: int
    z_m: NDArray[np.float64]
    force_N: NDArray[np.float64]

    @property
    def overshoot_fraction(self) -> float:
        """(final force - setpoint) / setpoint."""
        return (self.final_force_N - self.setpoint_N) / self.setpoint_N

    def summary(self, where: str) -> str:
        """One line: ``where`` (e.g. "on the hard surface"), contact, stop, overshoot."""
        return (
            f"{where}: contact at z = {self.contact_z_m:.5g} m, stopped at z = "
            f"{self.final_z_m:.5g} m with {self.final_force_N:.3g} N (setpoint "
            f"{self.setpoint_N:.3g} N, overshoot {100 * self.overshoot_fraction:+.1f} %) after "
            f"{self.steps} steps"
        )


def approach(
    move_z: MoveZ,
    read_force: ReadForce,
    spring_constant_N_per_m: float,
    start_z_m: float,
    config: ApproachConfig | None = None,
    *,
    in_contact: bool = False,
    feedback: Callable[[ApproachFeedback], None] | None = None,
    cancelled: Callable[[], bool] | None = None,
) -> ApproachResult:
    """Step the stage z up from ``start_z_m`` until the lever force reaches the setpoint.

    Parameters
    ----------
    move_z : callable
        ``move_z(z_m, speed_m_per_s) -> z_m``: the stage move (m, m/s), returns the z reached.
    read_force : callable
        ``read_force(label) -> (force_N, stderr_N)``: one reading of the lever force (N).
    spring_constant_N_per_m : float
        Nominal lever stiffness K_t (N/m), > 0: it sizes the steps.
    start_z_m : float
        Stage z now (m).
    config : ApproachConfig, optional
        Settings; default ``ApproachConfig()``.
    in_contact : bool, optional
        The tip already touches (a previous approach): refused, the force would be zeroed
        while pressing.
    feedback : callable, optional
        Called with an :class:`ApproachFeedback` after every step.
    cancelled : callable, optional
        Polled before every step; True raises
        :class:`~nbvs_ros.core.control.probe.ProbeCancelled`.

    Returns
    -------
    ApproachResult

    Raises
    ------
    ProbeError
        In contact already, a bad stiffness, or no contact within ``max_travel_m`` (the
        stage is moved back to ``start_z_m`` first).
    """
    cfg = config or ApproachConfig()
    if in_contact:
        raise ProbeError(
            "the tip is in contact (a previous approach): withdraw before approaching again"
        )
    if not (math.isfinite(spring_constant_N_per_m) and spring_constant_N_per_m > 0):
        raise ProbeError(
            f"spring constant {spring_constant_N_per_m!r} N/m must be finite and > 0; set the "
            "deflection_sensor's spring_constant_n_per_m"
        )
    free_N, sem_N = read_force("approach-0")
    # the force is the difference of two readings: sqrt(2) their standard error
    threshold = contact_threshold_N(sem_N * math.sqrt(2.0), cfg.setpoint_N)
    zs, forces = [float(start_z_m)], [0.0]
    contact, k_c = False, None  # k_c: measured contact stiffness dF/dz of the last step
    while forces[-1] < cfg.setpoint_N:
        check_cancelled(cancelled)
        step = next_approach_step_m(
            forces[-1],
            cfg.setpoint_N,
            spring_constant_N_per_m,
            contact,
            cfg.max_step_m,
            cfg.overshoot_fraction,
            contact_stiffness_N_per_m=k_c,
        )
        if zs[-1] + step - zs[0] > cfg.max_travel_m:
            move_z(zs[0], cfg.speed_m_per_s)
            raise ProbeError(_no_surface(cfg, zs[0], zs[-1], forces[-1], threshold))
        zs.append(move_z(zs[-1] + step, cfg.speed_m_per_s))
        forces.append(read_force(f"approach-{len(zs) - 1}")[0] - free_N)
        if contact and forces[-2] > threshold:
            k_c = (forces[-1] - forces[-2]) / (zs[-1] - zs[-2])
        contact = contact or forces[-1] > threshold
        if feedback is not None:
            fraction = (zs[-1] - zs[0]) / cfg.max_travel_m
            feedback(ApproachFeedback(zs[-1], forces[-1], fraction, contact))
    za, fa = np.array(zs), np.array(forces)
    early = fa <= max(EARLY_FRACTION * cfg.setpoint_N, 2 * threshold)
    return ApproachResult(
        contact_z_m=contact_point_z_m(za[early], fa[early], threshold),
        final_z_m=zs[-1],
        final_force_N=forces[-1],
        setpoint_N=cfg.setpoint_N,
        steps=len(zs) - 1,
        z_m=za,
        force_N=fa,
    )


def _no_surface(cfg: ApproachConfig, z0: float, z: float, force: float, threshold: float) -> str:
    return (
        f"approach found no surface within {cfg.max_travel_m:.3g} m of z travel (stage z "
        f"{z0:.4g} -> {z:.4g} m, force {force:.3g} N, contact threshold {threshold:.3g} N); "
        f"the stage went back to z = {z0:.4g} m: check the sample is under the tip, or raise "
        "approach_max_travel_m"
    )
