"""trajectory_server: makes desired force trajectories and serves them by id.

Services ``/nbvs/generate_trajectory`` (GenerateTrajectory) and ``/nbvs/get_trajectory``
(GetTrajectory); the current trajectory is latched on ``/nbvs/trajectory`` (Waveform, N).
Numerics: :func:`nbvs_ros.core.control.trajectory.make_trajectory`.

Request and defaults: the parameters ``kind``, ``rms_n``, ``preload_n``, ``duration_s``,
``cutoff_hz``, ``sample_rate_hz`` and ``f_min_hz`` are the defaults of a request.  A
TrajectorySpec field that is 0 (numbers) or '' (kind) takes the parameter; any other value
wins (:func:`nbvs_ros.msgconv.spec_settings`); ``seed`` is always the request's.  The merged
settings are checked with :func:`nbvs_ros.core.control.trajectory.check_settings` (the rule the CLI
applies before launching) and the reply's message states them all.  ``allow_low_preload``
(parameter only) accepts preload < 5 x rms (the record must still stay > 0).
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

from nbvs_msgs.msg import Waveform
from nbvs_msgs.srv import GenerateTrajectory, GetTrajectory
from rclpy.node import Node

from ..core.control.trajectory import (
    MIN_PRELOAD_TO_RMS,
    TRAJECTORY_KINDS,
    TrajectorySettings,
    check_settings,
    make_trajectory,
)
from ..graph import LATCHED_QOS, Topics
from ..msgconv import spec_settings, trajectory_message
from .defaults import TrajectoryServerDefaults
from .guard import guarded_service
from .params import Param, core_kwargs, declare, field_param
from .runner import run_node

_T = TrajectorySettings()

#: The defaults of a request's settings (a 0 / '' TrajectorySpec field takes these).
_TD = TrajectoryServerDefaults()
SETTING_PARAMS = (
    Param(
        "kind",
        _T.kind,
        "trajectory kind of a request with kind ''",
        choices=TRAJECTORY_KINDS,
        field="kind",
    ),
    field_param(_T, "rms_N", "rms of the fluctuating force (request rms_n 0)", "N", 1e-15, 1e-3),
    field_param(
        _T,
        "preload_N",
        f"static preload, mean force (request preload_n 0); >= {MIN_PRELOAD_TO_RMS:g} x rms",
        "N",
        1e-15,
        1e-3,
    ),
    field_param(_T, "duration_s", "record length (request duration_s 0)", "s", 1e-3, 1e5),
    field_param(_T, "cutoff_Hz", "band limit (request cutoff_hz 0)", "Hz", 1e-3, 5e7),
    field_param(
        _T,
        "sample_rate_Hz",
        "sample rate (request sample_rate_hz 0); must be the rig's",
        "Hz",
        1.0,
        1e8,
    ),
    field_param(
        _T,
        "f_min_Hz",
        "multisine / chirp lower frequency (request f_start_hz 0); unused by white noise",
        "Hz",
        1e-3,
        5e7,
    ),
    field_param(
        _T,
        "allow_low_preload",
        f"accept preload < {MIN_PRELOAD_TO_RMS:g} x rms (the force must still stay > 0)",
    ),
)

PARAMS = (
    *SETTING_PARAMS,
    Param(
        "max_samples",
        _TD.max_samples,
        "longest trajectory served (duration x sample rate; 8 bytes each)",
        min=64,
        max=200_000_000,
    ),
    Param(
        "max_stored_bytes",
        _TD.max_stored_bytes,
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
    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("trajectory_server", **node_kwargs)
        self.p = declare(self, PARAMS)
        self.store: OrderedDict[str, Waveform] = OrderedDict()
        self.current_id = ""
        self.counter = 0
        self.pub = self.create_publisher(Waveform, Topics.TRAJECTORY, LATCHED_QOS.profile())
        self.create_service(GenerateTrajectory, Topics.GENERATE_TRAJECTORY, self.on_generate)
        self.create_service(GetTrajectory, Topics.GET_TRAJECTORY, self.on_get)
        self.get_logger().info("ready: /nbvs/generate_trajectory, /nbvs/get_trajectory")

    def defaults(self) -> TrajectorySettings:
        """The request defaults: the setting parameters' current values."""
        return TrajectorySettings(**core_kwargs(TrajectorySettings, SETTING_PARAMS, self.p))

    @guarded_service("generate_trajectory")
    def on_generate(self, req, resp):
        try:
            s = spec_settings(req.spec, self.defaults())
            check_settings(s, self.p["max_samples"])
            kind, params = s.generator_params()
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
        f_min = f", f_min {s.f_min_Hz:g} Hz" if kind != "white_noise" else f", seed {s.seed}"
        resp.message = (
            f"{traj_id}: {traj.kind}, rms {s.rms_N:.4g} N, preload {s.preload_N:.4g} N, "
            f"duration {s.duration_s:g} s, cutoff {traj.cutoff_Hz:g} Hz, sample rate "
            f"{traj.sample_rate_Hz:g} Hz{f_min}; {traj.n_samples} samples"
            + (" (low preload allowed)" if s.allow_low_preload else "")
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
