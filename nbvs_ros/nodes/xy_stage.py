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

The stage also has a z axis (the sample height; larger z raises the sample toward the tip,
a smaller gap), moved by ``/nbvs/stage/move`` (nbvs_msgs/MoveStage: axes "z", "xy" or
"xyz") within [``z_min_m``, ``z_max_m``] at most at ``max_speed_m_per_s`` (a request's speed
is capped by it); ``select_surface`` keeps z.  ``point.z`` of the position is the stage z.
sim: the move takes |dz| / speed (sleeps; refused when longer than ``move_timeout_s``), then
the plant follows the position.  daq: a software-timed ramp of static AO writes on
``z_channel`` (V = z / ``z_gain_m_per_v``); no ``z_channel``, no z axis.  manual: no z axis.
At shutdown (also on SIGINT/SIGTERM) a stage above ``park_z_m`` moves z down to it: the tip
is withdrawn from the sample (logged "withdrawn: z from A to B m").

A move is refused while the driver executes a run or the learner learns (their action
status), since the tip is in contact then, and while another move is in progress.  A move
that succeeded waits ``settle_s`` before it is answered.
"""

from __future__ import annotations

import json
import math
import threading
import time
from dataclasses import replace
from typing import Any

from geometry_msgs.msg import PointStamped
from nbvs_msgs.srv import MoveStage, SelectSurface
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from ..backends.hardware.stage import (
    MANUAL_NO_Z,
    NO_Z_AXIS,
    SURFACES,
    DaqStage,
    DaqStageConfig,
    StageError,
    StagePosition,
)
from ..graph import LATCHED_QOS, Topics
from ..waiting import wait_until
from .busy import BusyWatcher
from .guard import guarded_service
from .params import Param, ParameterError, declare, field_param
from .runner import run_node
from .stage_settings import BACKENDS, StageConfig, move_problem, settings_problem

_S, _D = StageConfig(), DaqStageConfig()
_PARAMS = (
    field_param(_S, "backend", "what moves the stage", choices=BACKENDS),
    field_param(_S, "soft_x_m", "stage x of the soft sample", "m", -1.0, 1.0),
    field_param(_S, "soft_y_m", "stage y of the soft sample", "m", -1.0, 1.0),
    field_param(_S, "hard_x_m", "stage x of the hard reference", "m", -1.0, 1.0),
    field_param(_S, "hard_y_m", "stage y of the hard reference", "m", -1.0, 1.0),
    field_param(_S, "settle_s", "wait after a move before answering", "s", 0.0, 600.0),
    field_param(
        _S,
        "z_settle_s",
        "wait after a z-only move (approach step) before answering",
        "s",
        0.0,
        600.0,
    ),
    field_param(
        _S,
        "move_timeout_s",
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
    field_param(_S, "initial_z_m", "stage z (sample height) at start-up", "m", -1e-2, 1e-2),
    field_param(_S, "z_min_m", "lowest stage z (sample lowered: largest gap)", "m", -1e-2, 1e-2),
    field_param(_S, "z_max_m", "highest stage z (sample raised toward the tip)", "m", -1e-2, 1e-2),
    field_param(
        _S,
        "max_speed_m_per_s",
        "fastest z move (a request's max_speed_m_per_s is capped by it)",
        "m/s",
        1e-12,
        1.0,
    ),
    field_param(
        _S,
        "park_z_m",
        "safe z: at shutdown a stage above it moves down to it (tip withdrawn)",
        "m",
        -1e-2,
        1e-2,
    ),
    Param("z_channel", _D.z_channel, "daq: AO channel of the z positioner; empty = no z axis"),
    Param(
        "z_gain_m_per_v",
        _D.z_gain_m_per_V,
        "daq: z positioner travel per AO volt",
        "m/V",
        1e-12,
        1.0,
    ),
    field_param(
        _S,
        "confirm_timeout_s",
        "manual: how long to wait for the operator's confirmation",
        "s",
        1.0,
        3600.0,
    ),
)
#: Read at every move; the others configure the stage once at start-up.
LIVE_PARAMS = ("settle_s", "z_settle_s", "move_timeout_s", "confirm_timeout_s")
PARAMS = tuple(p if p.name in LIVE_PARAMS else replace(p, read_only=True) for p in _PARAMS)
#: How long a move waits for a goal that just ended to say so on its status topic (s).
STATUS_GRACE_S = 3.0


class XyStage(Node):
    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("xy_stage", **node_kwargs)
        self.p = declare(self, PARAMS)
        self.backend = self.p["backend"]
        try:
            self.places, cfg = settings_problem(self.p)
            self.daq: DaqStage | None = DaqStage(cfg) if cfg is not None else None
        except (ValueError, StageError) as exc:
            raise ParameterError(f"xy_stage parameters are inconsistent: {exc}") from None
        self.group = ReentrantCallbackGroup()
        self.moving = threading.Lock()
        self.cond = threading.Condition()
        self.plant: dict = {}  # sim: the plant's last answer
        self.confirmed = False  # manual: the operator's confirmation of the pending move
        self.pending: StagePosition | None = None
        self.position: StagePosition | None = None
        self.z_m = float(self.p["initial_z_m"])  # stage z, known from the start
        self.pub = self.create_publisher(PointStamped, Topics.STAGE_POSITION, LATCHED_QOS.profile())
        self.create_service(
            SelectSurface, Topics.SELECT_SURFACE, self.on_select, callback_group=self.group
        )
        self.create_service(MoveStage, Topics.STAGE_MOVE, self.on_move, callback_group=self.group)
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
        self.busy = BusyWatcher(self, callback_group=self.group)
        where = "; ".join(f"{s} at x={q.x_m:g}, y={q.y_m:g} m" for s, q in self.places.items())
        how = {
            "sim": "the simulated plant follows",
            "daq": f"AO {', '.join(self.daq.cfg.channels) if self.daq else ''} "
            f"({self.daq.transport if self.daq else ''})",
            "manual": f"the operator confirms on {Topics.STAGE_CONFIRM}",
        }[self.backend]
        self.get_logger().info(
            f"ready, backend {self.backend} ({how}); {where}; z = {self.z_m:g} m in "
            f"[{self.p['z_min_m']:g}, {self.p['z_max_m']:g}] m, {self.z_axis()}"
        )

    def z_axis(self) -> str:
        if self.backend == "manual" or (self.daq is not None and not self.daq.cfg.z_channel):
            return "no z axis"
        if self.daq is not None:
            return f"z on {self.daq.cfg.z_physical_channel}"
        return "z simulated"

    def busy_problem(self) -> str | None:
        """Why no move may start now (a run in progress), or None."""
        if self.busy.wait_idle(STATUS_GRACE_S):
            return None
        return (
            f"a run is in progress ({', '.join(self.busy.busy())}); the tip is in contact: "
            "move the stage between runs"
        )

    # -- callbacks -------------------------------------------------------------------------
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
        busy = self.busy_problem()
        if busy is not None:
            resp.success, resp.message = False, busy
            return resp
        if not self.moving.acquire(blocking=False):
            resp.success, resp.message = False, "another stage move is in progress; try again"
            return resp
        try:
            target = replace(self.places[req.surface], z_m=self.z_m)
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

    @guarded_service("stage move")
    def on_move(self, req, resp):
        try:
            return self._on_move(req, resp)
        finally:
            here = self.position
            resp.x_m = here.x_m if here else math.nan
            resp.y_m = here.y_m if here else math.nan
            resp.z_m = self.z_m

    def _on_move(self, req, resp):
        why = move_problem(req, self.p)
        if why is None and "z" in req.axes and self.backend == "manual":
            why = MANUAL_NO_Z
        if why is None and "z" in req.axes and self.daq is not None and not self.daq.cfg.z_channel:
            why = NO_Z_AXIS
        if why is None and req.axes == "z" and self.position is None:
            why = (
                "the stage's x, y are not known yet; select a surface (/nbvs/select_surface) "
                "or move with axes 'xyz' first"
            )
        speed = min(float(req.max_speed_m_per_s), self.p["max_speed_m_per_s"])
        dz = abs(req.z_m - self.z_m) if "z" in req.axes else 0.0
        if why is None and dz / speed > self.p["move_timeout_s"]:
            why = (
                f"the z move of {dz:g} m at {speed:g} m/s takes {dz / speed:g} s, more than "
                f"move_timeout_s = {self.p['move_timeout_s']:g} s; move faster or in steps"
            )
        if why is None:
            why = self.busy_problem()
        if why is not None:
            resp.success, resp.message = False, why
            self.get_logger().warning(f"move refused: {why}")
            return resp
        if not self.moving.acquire(blocking=False):
            resp.success, resp.message = False, "another stage move is in progress; try again"
            return resp
        try:
            here = self.position
            if "xy" in req.axes:
                x, y = float(req.x_m), float(req.y_m)
            else:
                assert here is not None
                x, y = here.x_m, here.y_m
            label = next((s for s, q in self.places.items() if (q.x_m, q.y_m) == (x, y)), "")
            z = float(req.z_m) if "z" in req.axes else self.z_m
            target = StagePosition(label, x, y, z)
            try:
                done = self.move(target, speed) if "xy" in req.axes else self.move_z(z, speed)
            except StageError as exc:
                resp.success, resp.message = False, str(exc)
                self.get_logger().error(resp.message)
                return resp
            time.sleep(self.p["settle_s" if "xy" in req.axes else "z_settle_s"])
            resp.success = True
            resp.message = f"stage at x={x:.6g}, y={y:.6g}, z={z:.6g} m: {done}"
            # z-only steps come by the hundred during an approach: debug level
            log = self.get_logger()
            (log.info if "xy" in req.axes else log.debug)(resp.message)
            return resp
        finally:
            self.moving.release()

    def before_shutdown(self) -> None:
        """SIGINT/SIGTERM (runner): a stage above park_z_m moves down to it (tip withdrawn).

        Like the driver's ramp to 0 V, this always happens: a move in progress is waited for
        (at most move_timeout_s); the simulated plant's answer is not (it is often going down
        too), the latched position says where the stage went.
        """
        park = self.p["park_z_m"]
        if self.z_m <= park:
            return
        got = self.moving.acquire(timeout=self.p["move_timeout_s"])
        try:
            start = self.z_m
            if start <= park:
                return
            speed = self.p["max_speed_m_per_s"]
            try:
                if self.backend == "sim":
                    time.sleep((start - park) / speed)
                    self.z_m = park
                    if self.position is not None:
                        self.publish(replace(self.position, z_m=park))
                else:
                    self.move_z(park, speed)
            except StageError as exc:
                self.get_logger().error(f"withdraw failed: {exc}")
                return
            self.get_logger().info(f"withdrawn: z from {start:.6g} to {park:.6g} m")
        finally:
            if got:
                self.moving.release()

    # -- backends --------------------------------------------------------------------------
    def move_z(self, z_m: float, speed_m_per_s: float) -> str:
        """Move z alone to ``z_m`` at ``speed_m_per_s``; what happened, or StageError."""
        start = self.z_m
        if self.backend == "daq":
            assert self.daq is not None
            volts = self.daq.move_z(start, z_m, speed_m_per_s)
            self.z_m = z_m
            if self.position is not None:
                self.publish(replace(self.position, z_m=z_m))
            return f"{self.daq.cfg.z_physical_channel} = {volts:.6g} V"
        if self.backend == "manual":
            raise StageError(MANUAL_NO_Z)
        time.sleep(abs(z_m - start) / speed_m_per_s)  # the simulated positioner's travel
        self.z_m = z_m
        if self.position is None:
            return "z moved (the plant follows at the first xy position)"
        return self.move_sim(replace(self.position, z_m=z_m))

    def move(self, target: StagePosition, speed_m_per_s: float | None = None) -> str:
        """Move to ``target`` with the configured backend; what happened, or StageError.

        A z other than the stage's (an "xyz" move, at ``speed_m_per_s``) is moved first
        when it lowers the sample, last when it raises it (the gap only grows mid-move).
        """
        speed = speed_m_per_s or self.p["max_speed_m_per_s"]
        lower = target.z_m < self.z_m
        notes = []
        if target.z_m != self.z_m and lower:
            notes.append(self.move_z(target.z_m, speed))
        if self.backend == "sim":
            if target.z_m != self.z_m:
                time.sleep(abs(target.z_m - self.z_m) / speed)
                self.z_m = target.z_m
            notes.append(self.move_sim(target))
            return "; ".join(notes)
        if self.backend == "daq":
            assert self.daq is not None
            volts = self.daq.move(target)
            self.publish(replace(target, z_m=self.z_m))
            chans = self.daq.cfg.channels
            notes.append(", ".join(f"{c} = {v:.6g} V" for c, v in zip(chans, volts, strict=False)))
        else:
            notes.append(self.move_manual(target))
        if target.z_m != self.z_m:
            notes.append(self.move_z(target.z_m, speed))
        return "; ".join(notes)

    def move_sim(self, target: StagePosition, timeout_s: float | None = None) -> str:
        stamp_ns = self.publish(target)
        timeout = self.p["move_timeout_s"] if timeout_s is None else timeout_s
        state: dict = wait_until(
            lambda: self.plant if self.plant.get("position_stamp_ns") == stamp_ns else {},
            timeout,
            f"sim_plant did not follow the stage within {timeout:g} s "
            f"(it answers on {Topics.SIM_PLANT_SURFACE}); is sim_plant running?",
            error=StageError,
            cond=self.cond,
        )
        if target.surface and state.get("surface") != target.surface:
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
        msg.point.x, msg.point.y, msg.point.z = target.x_m, target.y_m, target.z_m
        self.position = target
        self.pub.publish(msg)
        return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def main() -> int:
    return run_node(XyStage)


if __name__ == "__main__":
    raise SystemExit(main())
