"""trajectory_server: makes desired force trajectories and serves them by id.

Services ``/nbvs/generate_trajectory`` (GenerateTrajectory) and ``/nbvs/get_trajectory``
(GetTrajectory); the current trajectory is latched on ``/nbvs/trajectory`` (Waveform, N).
Numerics: :func:`nbvs_ros.core.trajectory.make_trajectory`.
"""

from __future__ import annotations

from collections import OrderedDict

from nbvs_msgs.msg import Waveform
from nbvs_msgs.srv import GenerateTrajectory, GetTrajectory
from rclpy.node import Node

from ..core.trajectory import make_trajectory
from ..graph import LATCHED_QOS, Topics
from ..msgconv import spec_to_params, trajectory_message
from .guard import guarded_service
from .params import Param, declare
from .runner import run_node

PARAMS = (
    Param(
        "max_samples",
        10_000_000,
        "longest trajectory served (duration x sample rate; 8 bytes each)",
        min=64,
        max=200_000_000,
    ),
    Param(
        "max_stored_bytes",
        256 * 2**20,
        "sample bytes of the trajectories kept for get_trajectory (oldest dropped first; "
        "the current one is always kept)",
        "B",
        2**20,
        2**34,
    ),
)


def _nbytes(msg: Waveform) -> int:
    return len(msg.samples) * 8


class TrajectoryServer(Node):
    def __init__(self) -> None:
        super().__init__("trajectory_server")
        self.p = declare(self, PARAMS)
        self.store: OrderedDict[str, Waveform] = OrderedDict()
        self.current_id = ""
        self.counter = 0
        self.pub = self.create_publisher(Waveform, Topics.TRAJECTORY, LATCHED_QOS.profile())
        self.create_service(GenerateTrajectory, Topics.GENERATE_TRAJECTORY, self.on_generate)
        self.create_service(GetTrajectory, Topics.GET_TRAJECTORY, self.on_get)
        self.get_logger().info("ready: /nbvs/generate_trajectory, /nbvs/get_trajectory")

    @guarded_service("generate_trajectory")
    def on_generate(self, req, resp):
        try:
            kind, params = spec_to_params(req.spec)
            traj = make_trajectory(kind, max_samples=self.p["max_samples"], **params)
        except ValueError as exc:
            resp.success, resp.message = False, f"trajectory refused: {exc}"
            self.get_logger().warning(resp.message)
            return resp
        self.counter += 1
        traj_id = f"traj-{self.counter:04d}-{traj.kind}"
        msg = trajectory_message(traj_id, traj)
        self.store[traj_id] = msg
        stored = sum(_nbytes(m) for m in self.store.values())
        while len(self.store) > 1 and stored > self.p["max_stored_bytes"]:
            _, old = self.store.popitem(last=False)
            stored -= _nbytes(old)
        self.current_id = traj_id
        self.pub.publish(msg)
        resp.success, resp.trajectory = True, msg
        resp.message = (
            f"{traj_id}: {traj.n_samples} samples at {traj.sample_rate_Hz:g} Hz, "
            f"cutoff {traj.cutoff_Hz:g} Hz, rms {traj.rms_N:.3g} N, preload "
            f"{traj.preload_N:.3g} N"
        )
        self.get_logger().info(resp.message)
        return resp

    @guarded_service("get_trajectory")
    def on_get(self, req, resp):
        traj_id = req.waveform_id or self.current_id
        if traj_id not in self.store:
            known = ", ".join(self.store) or "none yet"
            resp.success = False
            resp.message = (
                f"no trajectory {traj_id!r} (known: {known}); call /nbvs/generate_trajectory first"
            )
            return resp
        resp.success, resp.message, resp.trajectory = True, traj_id, self.store[traj_id]
        return resp


def main() -> int:
    return run_node(TrajectoryServer, num_threads=1)
