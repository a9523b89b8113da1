"""Session options and the session's error (ROS-message types only, no rclpy)."""

from __future__ import annotations

from dataclasses import dataclass, field

from nbvs_msgs.msg import TrajectorySpec


class SessionError(RuntimeError):
    """The session cannot go on; the message names the step and the node."""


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
