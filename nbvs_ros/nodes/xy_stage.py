"""xy_stage: the sample stage; serves ``/nbvs/select_surface`` by moving the sample holder.

On a rig the tip stays put and the stage brings the soft sample or the hard reference under
it.  Each surface is a stage position in m (``soft_x_m``, ``soft_y_m``, ``hard_x_m``,
``hard_y_m``).  After every move the node publishes where the stage is, latched, on
``/nbvs/stage/position`` (geometry_msgs/PointStamped, m, ``header.frame_id`` = the surface),
so every bag records where each of its runs was taken.  Backends (``backend``):

* ``sim``: the simulated stage of the ``sim_plant`` node.  The position message *is* the
  move: sim_plant follows the stage and decides from the x position alone (its
  ``hard_reference_x_m``: where the hard reference sits on the holder) which surface is under
  the tip, as a real plant would; it answers on its private latched
  ``/nbvs/sim_plant/surface``.  The move succeeds when the plant has followed (within
  ``move_timeout_s``) and put the tip on the surface asked for.
* ``daq``: static AO voltages (position / ``stage_gain_m_per_v``) on ``x_channel`` (and
  ``y_channel``) through NI's ``nidaqmx`` library, local driver or gRPC (``grpc_address``);
  the DAQmx error code is named in a failed move's message.
* ``manual``: logs "move the stage to the <surface> (x=..., y=... m) and call
  /nbvs/xy_stage/confirm" and waits up to ``confirm_timeout_s`` for a std_srvs/Trigger on
  ``/nbvs/xy_stage/confirm``; no confirmation answers select_surface with success = false.

A move is refused while the driver executes a run or the learner learns (their action
status), since the tip is in contact then, and while another move is in progress.  A move
that succeeded waits ``settle_s`` before it is answered.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import replace

from action_msgs.msg import GoalStatus, GoalStatusArray
from geometry_msgs.msg import PointStamped
from nbvs_msgs.srv import SelectSurface
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from ..backends.stage import (
    SURFACES,
    DaqStage,
    DaqStageConfig,
    StageError,
    StagePosition,
    stage_positions,
    stage_volts,
)
from ..core.rig import HARD_X_M, SOFT_X_M
from ..graph import ACTION_STATUS_QOS, LATCHED_QOS, Topics
from ..waiting import wait_until
from .guard import guarded_service
from .params import Param, ParameterError, declare
from .runner import run_node

BACKENDS = ("sim", "daq", "manual")
_D = DaqStageConfig()
_PARAMS = (
    Param("backend", "sim", "what moves the stage", choices=BACKENDS),
    Param("soft_x_m", SOFT_X_M, "stage x of the soft sample", "m", -1.0, 1.0),
    Param("soft_y_m", 0.0, "stage y of the soft sample", "m", -1.0, 1.0),
    Param("hard_x_m", HARD_X_M, "stage x of the hard reference", "m", -1.0, 1.0),
    Param("hard_y_m", 0.0, "stage y of the hard reference", "m", -1.0, 1.0),
    Param("settle_s", 0.2, "wait after a move before answering", "s", 0.0, 600.0),
    Param(
        "move_timeout_s",
        10.0,
        "longest move: the simulated plant's answer, the DAQ write",
        "s",
        0.1,
        600.0,
    ),
    Param("device", _D.device, "daq: NI-DAQmx device of the stage's AO channels"),
    Param("x_channel", _D.x_channel, "daq: AO channel of the stage x input (e.g. Dev1/ao1)"),
    Param("y_channel", _D.y_channel, "daq: AO channel of the stage y input; empty = no y axis"),
    Param(
        "stage_gain_m_per_v",
        _D.gain_m_per_V,
        "daq: stage travel per AO volt (x and y)",
        "m/V",
        1e-9,
        1.0,
    ),
    Param("ao_min_v", _D.ao_min_V, "daq: AO range minimum of the stage channels", "V", -10.0, 10.0),
    Param("ao_max_v", _D.ao_max_V, "daq: AO range maximum of the stage channels", "V", -10.0, 10.0),
    Param("grpc_address", _D.grpc_address, "daq: NI gRPC Device Server host:port; empty = local"),
    Param(
        "confirm_timeout_s",
        300.0,
        "manual: how long to wait for the operator's confirmation",
        "s",
        1.0,
        3600.0,
    ),
)
#: Read at every move; the others configure the stage once at start-up.
LIVE_PARAMS = ("settle_s", "move_timeout_s", "confirm_timeout_s")
PARAMS = tuple(p if p.name in LIVE_PARAMS else replace(p, read_only=True) for p in _PARAMS)
#: How long a move waits for a goal that just ended to say so on its status topic (s).
STATUS_GRACE_S = 3.0
#: Goal states in which the tip may be in contact: no stage move then.
_ACTIVE = (GoalStatus.STATUS_ACCEPTED, GoalStatus.STATUS_EXECUTING, GoalStatus.STATUS_CANCELING)


def daq_config(p: dict) -> DaqStageConfig:
    return DaqStageConfig(
        device=p["device"],
        x_channel=p["x_channel"],
        y_channel=p["y_channel"],
        gain_m_per_V=p["stage_gain_m_per_v"],
        ao_min_V=p["ao_min_v"],
        ao_max_V=p["ao_max_v"],
        grpc_address=p["grpc_address"],
        timeout_s=p["move_timeout_s"],
    )


class XyStage(Node):
    def __init__(self) -> None:
        super().__init__("xy_stage")
        self.p = declare(self, PARAMS)
        self.backend = self.p["backend"]
        try:
            self.places = stage_positions(
                self.p["soft_x_m"], self.p["soft_y_m"], self.p["hard_x_m"], self.p["hard_y_m"]
            )
            self.daq: DaqStage | None = None
            if self.backend == "daq":
                cfg = daq_config(self.p)
                if cfg.ao_min_V >= cfg.ao_max_V:
                    raise ValueError(
                        f"ao_min_v = {cfg.ao_min_V:g} V is not below ao_max_v = "
                        f"{cfg.ao_max_V:g} V; give the AO range as min < max"
                    )
                if not cfg.x_channel.strip():
                    raise ValueError("x_channel is empty; name the stage x AO (e.g. Dev1/ao1)")
                for place in self.places.values():
                    stage_volts(cfg, place)  # both surfaces reachable, or refuse now
                self.daq = DaqStage(cfg)
        except (ValueError, StageError) as exc:
            raise ParameterError(f"xy_stage parameters are inconsistent: {exc}") from None
        self.group = ReentrantCallbackGroup()
        self.moving = threading.Lock()
        self.cond = threading.Condition()
        self.plant: dict = {}  # sim: the plant's last answer
        self.confirmed = False  # manual: the operator's confirmation of the pending move
        self.pending: StagePosition | None = None
        self.position: StagePosition | None = None
        self.active_goals: dict[str, bool] = {}
        self.pub = self.create_publisher(PointStamped, Topics.STAGE_POSITION, LATCHED_QOS.profile())
        self.create_service(
            SelectSurface, Topics.SELECT_SURFACE, self.on_select, callback_group=self.group
        )
        if self.backend == "manual":
            self.create_service(
                Trigger, Topics.STAGE_CONFIRM, self.on_confirm, callback_group=self.group
            )
        if self.backend == "sim":
            self.create_subscription(
                String,
                Topics.SIM_PLANT_SURFACE,
                self.on_plant,
                LATCHED_QOS.profile(),
                callback_group=self.group,
            )
        for action in (Topics.EXECUTE, Topics.LEARN):
            self.create_subscription(
                GoalStatusArray,
                f"{action}/_action/status",
                lambda msg, a=action: self.on_status(a, msg),
                ACTION_STATUS_QOS.profile(),
                callback_group=self.group,
            )
        where = "; ".join(f"{s} at x={q.x_m:g}, y={q.y_m:g} m" for s, q in self.places.items())
        how = {
            "sim": "the simulated plant follows",
            "daq": f"AO {', '.join(self.daq.cfg.channels) if self.daq else ''} "
            f"({self.daq.transport if self.daq else ''})",
            "manual": f"the operator confirms on {Topics.STAGE_CONFIRM}",
        }[self.backend]
        self.get_logger().info(f"ready, backend {self.backend} ({how}); {where}")

    def busy(self) -> list[str]:
        """The actions with a goal in progress (the tip may be in contact)."""
        return [a for a, on in self.active_goals.items() if on]

    # -- callbacks -------------------------------------------------------------------------
    def on_status(self, action: str, msg: GoalStatusArray) -> None:
        self.active_goals[action] = any(s.status in _ACTIVE for s in msg.status_list)

    def on_plant(self, msg: String) -> None:
        try:
            state = json.loads(msg.data)
        except ValueError:
            return
        with self.cond:
            self.plant = state if isinstance(state, dict) else {}
            self.cond.notify_all()

    @guarded_service("confirm")
    def on_confirm(self, _req, resp):
        with self.cond:
            if self.pending is None:
                resp.success, resp.message = False, "no stage move is waiting for confirmation"
                return resp
            self.confirmed = True
            self.cond.notify_all()
            resp.success = True
            resp.message = f"confirmed: stage at {self.pending.describe()}"
        return resp

    @guarded_service("select_surface")
    def on_select(self, req, resp):
        resp.surface = self.position.surface if self.position else ""
        if req.surface not in SURFACES:
            resp.success = False
            resp.message = f"unknown surface {req.surface!r}; use one of {', '.join(SURFACES)}"
            return resp
        # A goal's final status travels apart from its result: a session that just got the
        # learner's result may be here before the status says the goal is done.
        try:
            wait_until(lambda: not self.busy(), STATUS_GRACE_S, "", poll_s=0.02)
        except TimeoutError:
            busy = self.busy()
            resp.success = False
            resp.message = (
                f"a run is in progress ({', '.join(busy)}); the tip is in contact: move the "
                "stage between runs"
            )
            return resp
        if not self.moving.acquire(blocking=False):
            resp.success, resp.message = False, "another stage move is in progress; try again"
            return resp
        try:
            target = self.places[req.surface]
            try:
                done = self.move(target)
            except StageError as exc:
                resp.success, resp.message = False, str(exc)
                self.get_logger().error(resp.message)
                return resp
            time.sleep(self.p["settle_s"])
            resp.success, resp.message = True, f"stage at {target.describe()}: {done}"
            resp.surface = target.surface
            self.get_logger().info(resp.message)
            return resp
        finally:
            self.moving.release()

    # -- backends --------------------------------------------------------------------------
    def move(self, target: StagePosition) -> str:
        """Move to ``target`` with the configured backend; what happened, or StageError."""
        if self.backend == "sim":
            return self.move_sim(target)
        if self.backend == "daq":
            assert self.daq is not None
            volts = self.daq.move(target)
            self.publish(target)
            chans = self.daq.cfg.channels
            return ", ".join(f"{c} = {v:.6g} V" for c, v in zip(chans, volts, strict=False))
        return self.move_manual(target)

    def move_sim(self, target: StagePosition) -> str:
        stamp_ns = self.publish(target)
        state = wait_until(
            lambda: self.plant if self.plant.get("position_stamp_ns") == stamp_ns else None,
            self.p["move_timeout_s"],
            f"sim_plant did not follow the stage within {self.p['move_timeout_s']:g} s "
            f"(it answers on {Topics.SIM_PLANT_SURFACE}); is sim_plant running?",
            error=StageError,
            cond=self.cond,
        )
        if state.get("surface") != target.surface:
            raise StageError(
                f"the stage is at x={target.x_m:g} m but sim_plant put the tip on the "
                f"{state.get('surface')} surface: its hard_reference_x_m disagrees with "
                "xy_stage's positions; put hard_x_m at or above it and soft_x_m below it"
            )
        return "the simulated plant followed"

    def move_manual(self, target: StagePosition) -> str:
        timeout = self.p["confirm_timeout_s"]
        with self.cond:
            self.pending, self.confirmed = target, False
        self.get_logger().warning(
            f"move the stage to {target.describe()} and call {Topics.STAGE_CONFIRM}"
        )
        try:
            wait_until(
                lambda: self.confirmed,
                timeout,
                f"no confirmation on {Topics.STAGE_CONFIRM} within {timeout:g} s: move the stage "
                f"to {target.describe()}, then call the service (ros2 service call "
                f"{Topics.STAGE_CONFIRM} std_srvs/srv/Trigger), or raise confirm_timeout_s",
                error=StageError,
                cond=self.cond,
            )
        finally:
            with self.cond:
                self.pending = None
        self.publish(target)
        return "confirmed by the operator"

    def publish(self, target: StagePosition) -> int:
        """Latch ``target`` on /nbvs/stage/position; its stamp (ns)."""
        msg = PointStamped()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = target.surface
        msg.point.x, msg.point.y, msg.point.z = target.x_m, target.y_m, 0.0
        self.position = target
        self.pub.publish(msg)
        return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def main() -> int:
    return run_node(XyStage)


if __name__ == "__main__":
    raise SystemExit(main())
