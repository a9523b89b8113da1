"""xy_stage's settings and the checks of its settings and requests (no ROS).

:class:`StageConfig` holds the defaults of xy_stage's own parameters (the DAQ ones come from
:class:`~nbvs_ros.backends.hardware.stage.DaqStageConfig`); :func:`settings_problem` refuses an
inconsistent set at start-up and :func:`move_problem` a MoveStage request before anything
moves, each with one line naming the problem and the fix.  The checks take the node's
parameter values by their ROS names.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..backends.hardware.stage import (
    DaqStageConfig,
    StagePosition,
    stage_positions,
    stage_volts,
    z_volts,
)
from ..core.model.rig import HARD_X_M, SOFT_X_M

__all__ = [
    "AXES",
    "BACKENDS",
    "StageConfig",
    "daq_config",
    "move_problem",
    "settings_problem",
    "z_travel_problem",
]

#: What can move the stage.
BACKENDS = ("sim", "daq", "manual")
#: The axes of a MoveStage request.
AXES = ("z", "xy", "xyz")


@dataclass(frozen=True)
class StageConfig:
    """xy_stage's own settings (SI): surfaces, timing, z travel; defaults of the simulated rig.

    Attributes
    ----------
    backend : str
        What moves the stage: ``sim``, ``daq`` or ``manual``.
    soft_x_m, soft_y_m, hard_x_m, hard_y_m : float
        Stage positions of the soft sample and the hard reference (m): the rig's layout.
    settle_s : float
        Wait after a lateral move before answering (s), 0.2 s.
    z_settle_s : float
        Wait after a z-only move (an approach step) before answering (s), 2 ms.
    move_timeout_s : float
        Longest move: the simulated plant's answer, the DAQ write (s); the DAQ's timeout.
    initial_z_m : float
        Stage z at start-up (m), 0.
    z_min_m, z_max_m : float
        z travel (m), +-100 um.
    max_speed_m_per_s : float
        Fastest z move (m/s), 20 um/s; a request's speed is capped by it.
    park_z_m : float
        Safe z (m), 0: at shutdown a stage above it moves down to it (tip withdrawn).
    confirm_timeout_s : float
        Manual backend: how long to wait for the operator's confirmation (s), 300 s.
    """

    backend: str = "sim"
    soft_x_m: float = SOFT_X_M
    soft_y_m: float = 0.0
    hard_x_m: float = HARD_X_M
    hard_y_m: float = 0.0
    settle_s: float = 0.2
    z_settle_s: float = 0.002
    move_timeout_s: float = DaqStageConfig.timeout_s
    initial_z_m: float = 0.0
    z_min_m: float = -100e-6
    z_max_m: float = 100e-6
    max_speed_m_per_s: float = 20e-6
    park_z_m: float = 0.0
    confirm_timeout_s: float = 300.0


def daq_config(p: Mapping[str, Any]) -> DaqStageConfig:
    """The DAQ backend's settings from the parameter values ``p``."""
    return DaqStageConfig(
        device=p["device"],
        x_channel=p["x_channel"],
        y_channel=p["y_channel"],
        gain_m_per_V=p["stage_gain_m_per_v"],
        ao_min_V=p["ao_min_v"],
        ao_max_V=p["ao_max_v"],
        grpc_address=p["grpc_address"],
        timeout_s=p["move_timeout_s"],
        z_channel=p["z_channel"],
        z_gain_m_per_V=p["z_gain_m_per_v"],
    )


def z_travel_problem(p: Mapping[str, Any]) -> str | None:
    """Why the z parameters are inconsistent (one line), or None."""
    lo, hi = p["z_min_m"], p["z_max_m"]
    if lo >= hi:
        return f"z_min_m = {lo:g} m is not below z_max_m = {hi:g} m; give z_min_m < z_max_m"
    for name in ("initial_z_m", "park_z_m"):
        if not lo <= p[name] <= hi:
            return (
                f"{name} = {p[name]:g} m is outside the z travel [{lo:g}, {hi:g}] m; put it "
                "inside z_min_m..z_max_m"
            )
    return None


def settings_problem(
    p: Mapping[str, Any],
) -> tuple[dict[str, StagePosition], DaqStageConfig | None]:
    """The surfaces' positions and (backend daq) the DAQ settings of parameter values ``p``.

    Raises
    ------
    ValueError or StageError
        One line: surfaces at one place, z travel inconsistent, an AO range or channel
        missing, a surface or the z travel beyond the AO range.
    """
    places = stage_positions(p["soft_x_m"], p["soft_y_m"], p["hard_x_m"], p["hard_y_m"])
    why = z_travel_problem(p)
    if why is not None:
        raise ValueError(why)
    if p["backend"] != "daq":
        return places, None
    cfg = daq_config(p)
    if cfg.ao_min_V >= cfg.ao_max_V:
        raise ValueError(
            f"ao_min_v = {cfg.ao_min_V:g} V is not below ao_max_v = {cfg.ao_max_V:g} V; give "
            "the AO range as min < max"
        )
    if not cfg.x_channel.strip():
        raise ValueError("x_channel is empty; name the stage x AO (e.g. Dev1/ao1)")
    for place in places.values():
        stage_volts(cfg, place)  # both surfaces reachable, or refuse now
    if cfg.z_channel.strip():
        for z in (p["z_min_m"], p["z_max_m"]):
            z_volts(cfg, z)  # the whole z travel reachable, or refuse now
    return places, cfg


def move_problem(req: Any, p: Mapping[str, Any]) -> str | None:
    """Why a MoveStage request is refused before anything moves (one line), or None."""
    if req.axes not in AXES:
        return f"unknown axes {req.axes!r}; use one of {', '.join(AXES)}"
    for name in (("x_m", "y_m") if "xy" in req.axes else ()) + (
        ("z_m",) if "z" in req.axes else ()
    ):
        if not math.isfinite(getattr(req, name)):
            return f"{name} = {getattr(req, name)!r} is not finite; give a position in m"
    if "z" in req.axes and not p["z_min_m"] <= req.z_m <= p["z_max_m"]:
        return (
            f"z_m = {req.z_m:g} m is outside the z travel [{p['z_min_m']:g}, "
            f"{p['z_max_m']:g}] m (z_min_m, z_max_m); give a height inside it"
        )
    speed = req.max_speed_m_per_s
    if not (math.isfinite(speed) and speed > 0):
        return f"max_speed_m_per_s = {speed!r} must be finite and > 0 m/s; give a speed"
    return None
