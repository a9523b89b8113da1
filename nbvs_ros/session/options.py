"""Session options and the session's error (ROS-message types only, no rclpy)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from nbvs_msgs.msg import TrajectorySpec

from ..errors import NbvsError

#: A node absent from the graph this long (s) has left it (the liveness check; the
#: session's wait for a withdraw after a failure).
GONE_AFTER_S = 2.0


class SessionError(NbvsError, RuntimeError):
    """The session cannot go on; the message names the step and the node."""


class SettingsRefused(SessionError):
    """The session's settings do not fit the running graph (a usage error: fix the flags)."""


class NodeDied(SessionError):
    """A node of the graph died; ``nodes`` names it (them, when they cannot be told apart)."""

    def __init__(self, message: str, nodes: tuple[str, ...]) -> None:
        super().__init__(message)
        self.nodes = nodes


@dataclass
class SessionOptions:
    session_id: str
    spec: TrajectorySpec = field(default_factory=TrajectorySpec)
    max_iterations: int = 6
    target_e2_percent: float = 0.0
    order: int = 4
    method: str = "joint"
    preroll_s: float = 1.0
    step_timeout_s: float = 300.0
    #: Record the session: a recorder must answer (waited for up to RECORDER_WAIT_S).  False
    #: (``nbvs measure --no-record``) for a graph known to have no recorder.
    record: bool = True
    #: The trajectory settings asked for (core SI names, None = the server's parameter), as
    #: ``spec`` carries them.  When given, they are checked against the running graph's
    #: trajectory_server, driver and estimator before anything is activated or recorded
    #: (:func:`~nbvs_ros.session.trajectory.check_against_graph`).
    trajectory_request: dict[str, Any] | None = None
    #: The user allowed preload < 5 x rms (``--force-preload``).
    force_preload: bool = False
    #: ``--calibrate``: approach and calibrate the cantilever (hard reference: force-curve
    #: sensitivity, then a thermal tune) before learning, apply the calibration to the
    #: deflection sensor, approach the sample to the preload, and withdraw at the end and
    #: on any failure.
    calibrate: bool = False
    #: ``nbvs calibrate``: only the calibration sequence (no learning); ``apply_calibration``
    #: then also sets it on the running deflection sensor.
    calibrate_only: bool = False
    #: Approach the sample to the preload before learning (then hand the loading to the
    #: piezo just off the contact point) and withdraw at the end: ``nbvs map --approach``
    #: between points; ``calibrate`` implies it.
    approach: bool = False
    apply_calibration: bool = False
    #: A map point (``nbvs map``): move the stage laterally to (x, y) (m, stage frame)
    #: instead of selecting the soft surface's position.
    position_m: tuple[float, float] | None = None
    #: Warm start: the input (nbvs_msgs/Waveform, V) MIIC's first iteration plays instead of
    #: u_0, e.g. the one learned at the previous map point; None = cold start.
    initial_input: Any = None
    #: The recorder's bag group (a safe id, e.g. the map id): the session id must then be
    #: ``<bag_group>.<name>`` and the bag is ``<bag_root>/<bag_group>/<name>/``.
    bag_group: str = ""
