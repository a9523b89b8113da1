"""The session's trajectory settings checked against a running graph, before learning.

``nbvs measure`` runs on a graph it did not start: the settings a user asked for are merged
with the running trajectory_server's parameters (the same rule the server applies,
:func:`nbvs_ros.msgconv.spec_settings`) and checked with the same core rule
(:func:`nbvs_ros.core.control.trajectory.check_settings`), and the rig's sample rate and the
estimator's fitted band must fit the trajectory.  A mismatch is one line
(:class:`SettingsRefused`) before anything is activated or recorded.
"""

from __future__ import annotations

from typing import Any

from ..core.control.trajectory import MIN_PRELOAD_TO_RMS, TrajectorySettings, check_settings
from ..core.control.trajectory import resolve_settings as _resolve
from ..graph import ros_name
from .graph_client import GraphClient
from .options import SettingsRefused


def server_defaults(params: dict[str, Any]) -> TrajectorySettings:
    """The request defaults of a trajectory_server from its parameter values."""
    base = TrajectorySettings()
    kw = {f: params[ros_name(f)] for f in base.__dict__ if ros_name(f) in params}
    return TrajectorySettings(**{**base.__dict__, **kw})


def check_against_graph(
    graph: GraphClient, request: dict[str, Any], force_preload: bool = False
) -> TrajectorySettings:
    """The settings the session will run with; SettingsRefused (one line) if they cannot.

    ``request``: core names (``rms_N``...), None = the server's parameter.
    """
    srv = graph.node_parameters("trajectory_server")
    defaults = server_defaults(srv)
    try:
        settings = _resolve(defaults, **dict(request, allow_low_preload=force_preload))
        check_settings(settings, int(srv.get("max_samples", 10**7)))
    except ValueError as exc:
        raise SettingsRefused(f"trajectory refused: {exc}") from None
    low = settings.preload_N < MIN_PRELOAD_TO_RMS * settings.rms_N
    if low and not defaults.allow_low_preload:
        raise SettingsRefused(
            f"--force-preload: the running trajectory_server refuses preload < "
            f"{MIN_PRELOAD_TO_RMS:g} x rms (its allow_low_preload is false); set "
            "allow_low_preload: true in its params file (or `ros2 param set "
            "/trajectory_server allow_low_preload true`), or raise --preload"
        )
    # Both nodes are required by every session (wait_ready waited for them); their parameters
    # are always read: a look at the node names can miss a node discovery has not listed yet.
    rate = float(graph.node_parameters("z_piezo_driver").get("sample_rate_hz", 0.0))
    if rate and abs(settings.sample_rate_Hz - rate) > 1e-9 * rate:
        asked = (
            f"--sample-rate {settings.sample_rate_Hz:g} Hz"
            if request.get("sample_rate_Hz") is not None
            else f"the trajectory_server's sample_rate_hz {settings.sample_rate_Hz:g} Hz"
        )
        raise SettingsRefused(
            f"{asked} differs from the running z_piezo_driver's {rate:g} Hz (the rig "
            f"refuses blocks at another rate); omit --sample-rate, or restart the graph "
            f"with sample_rate_hz {settings.sample_rate_Hz:g} for the rig, z_piezo_driver "
            "and trajectory_server"
        )
    band = float(graph.node_parameters("compliance_estimator").get("cutoff_hz", 0.0))
    if band > settings.cutoff_Hz * (1 + 1e-9):
        raise SettingsRefused(
            f"the running compliance_estimator fits up to cutoff_hz {band:g} Hz but the "
            f"trajectory's band ends at {settings.cutoff_Hz:g} Hz (nothing excited above "
            f"it); set `ros2 param set /compliance_estimator cutoff_hz "
            f"{settings.cutoff_Hz:g}`, or raise --cutoff to {band:g}"
        )
    return settings
