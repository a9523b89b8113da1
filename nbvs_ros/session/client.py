"""The session orchestrator: one NBVS measurement as ordinary service and action calls.

generate trajectory -> activate driver and sensor -> select soft -> learn (MIIC) -> select hard
-> replay the learned input -> estimate.  Every step is a call a lab script could make too.
While waiting, ``check_alive`` is polled (a dead node process, a node gone from the graph):
the session then fails within about a second with a message naming the node.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable

import numpy as np
from geometry_msgs.msg import PointStamped
from nbvs_msgs.action import ExecuteWaveform, LearnTrajectory, Withdraw
from nbvs_msgs.msg import IterationReport, TrajectorySpec
from nbvs_msgs.srv import EstimateCompliance, GenerateTrajectory, MoveStage, SelectSurface
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import String

from ..graph import EVENT_QOS, LATCHED_QOS, LIFECYCLE_NODES, Topics
from ..msgconv import trajectory_record
from ..nodes.actions import SafeActionClient as ActionClient
from ..waiting import wait_future, wait_until
from .graph_client import GraphClient
from .options import GONE_AFTER_S, NodeDied, SessionError, SessionOptions
from .probe import ProbeClient
from .recording import RecorderLink
from .results import error_fields, summary
from .trajectory import check_against_graph


def traj_preload(traj) -> float:
    """The preload (mean force, N) of a Waveform trajectory."""
    return float(np.asarray(traj.samples, dtype=np.float64).mean())


class SessionClient(GraphClient):
    """Drives a running graph through one session from a node spun elsewhere."""

    def __init__(
        self, node: Node, check_alive: Callable[[], None], say: Callable[[str], None] = print
    ) -> None:
        super().__init__(node, check_alive, say)
        self.learn_client = ActionClient(node, LearnTrajectory, Topics.LEARN)
        self.exec_client = ActionClient(node, ExecuteWaveform, Topics.EXECUTE)
        self.gen = node.create_client(GenerateTrajectory, Topics.GENERATE_TRAJECTORY)
        self.select_srv = node.create_client(SelectSurface, Topics.SELECT_SURFACE)
        self.estimate_srv = node.create_client(EstimateCompliance, Topics.ESTIMATE)
        self.recorder = RecorderLink(self)
        # Where the stage put each surface (from the latched /nbvs/stage/position), for the
        # session JSON; the bag has the messages themselves.
        self.stage: dict[str, dict[str, float]] = {}
        self._positions: dict[str, PointStamped] = {}
        node.create_subscription(
            PointStamped, Topics.STAGE_POSITION, self._on_stage_position, LATCHED_QOS.profile()
        )
        # The rig's description (latched /nbvs/rig/info from sim_plant or daq_rig).
        self._rig_info: dict | None = None
        node.create_subscription(String, Topics.RIG_INFO, self._on_rig_info, LATCHED_QOS.profile())
        self._inflight = None  # goal handle of the action in progress (cancelled on failure)
        self.bag = ""  # the bag of the session in progress (known to the caller on failure)
        self.probe = ProbeClient(self)
        self.calibration: dict | None = None
        self.withdrawn = False  # a failed session lifted the tip
        self.learned_input = None  # the Waveform the last learning returned (a warm start)

    def wait_ready(self, timeout_s: float = 60.0, probe: bool = False, move: bool = False) -> None:
        """Wait until every service and action server of the graph is discoverable
        (``probe``: probe_controller's and the stage's z move too)."""
        pending = {
            "trajectory_server (/nbvs/generate_trajectory)": self.gen.service_is_ready,
            "xy_stage (/nbvs/select_surface)": self.select_srv.service_is_ready,
            "compliance_estimator (/nbvs/estimate_compliance)": self.estimate_srv.service_is_ready,
            "miic_learner (/nbvs/learn_trajectory)": self.learn_client.server_is_ready,
            "z_piezo_driver (/nbvs/execute_waveform)": self.exec_client.server_is_ready,
        }
        if probe:
            pending.update(self.probe.pending())
        if move:
            pending["xy_stage (/nbvs/stage/move)"] = self.probe.move_srv.service_is_ready
        self._wait_all(pending, timeout_s)

    def _on_rig_info(self, msg) -> None:
        try:
            info = json.loads(msg.data)
        except ValueError:
            return  # not a rig description: never let it stop our executor
        if isinstance(info, dict):
            self._rig_info = info

    def _on_stage_position(self, msg: PointStamped) -> None:
        self._positions[msg.header.frame_id] = msg

    def rig_info(self, timeout_s: float | None = None) -> dict:
        """The latched rig description (backend, transport, latency_samples, ...).

        Waited for briefly (it is latched at the rig node's start-up); a rig node that does
        not publish it gives ``{"backend": "unknown"}`` and a warning, never a failure.
        """
        timeout_s = RIG_INFO_WAIT_S if timeout_s is None else timeout_s
        try:
            return dict(wait_until(lambda: self._rig_info, timeout_s, "", poll_s=0.05))
        except TimeoutError:
            self.say(
                f"warning: no rig description on {Topics.RIG_INFO} within {timeout_s:g} s; "
                "the session JSON says rig backend 'unknown'"
            )
            return {"backend": "unknown"}

    def failure(self, message: str) -> SessionError:
        """The error for a step a node answered with failure - or for the node behind it.

        A node's death often reaches us first as another node's failure (``nbvs launch``
        stops the whole graph when one node dies, and the learner then reports its run
        cancelled); the liveness check, which names the dead node, may need a moment
        longer.  Give it ``CAUSE_WAIT_S``: its error wins when it comes.
        """
        deadline = time.monotonic() + CAUSE_WAIT_S
        try:
            while time.monotonic() < deadline:
                self.check_alive()
                time.sleep(0.1)
        except SessionError as cause:
            return cause
        return SessionError(message)

    # -- steps --------------------------------------------------------------------------------
    def generate(self, spec: TrajectorySpec):
        resp = self.wait(
            self.gen.call_async(GenerateTrajectory.Request(spec=spec)),
            30.0,
            "trajectory_server generate_trajectory",
        )
        if not resp.success:
            raise self.failure(f"trajectory_server: {resp.message}")
        self.say(f"trajectory: {resp.message}")
        return resp.trajectory

    def select(self, surface: str) -> None:
        """Move the stage to ``surface``; its position goes to ``self.stage``."""
        since_ns = self.node.get_clock().now().nanoseconds
        resp = self.wait(
            self.select_srv.call_async(SelectSurface.Request(surface=surface)),
            SELECT_TIMEOUT_S,
            "xy_stage select_surface",
        )
        if not resp.success:
            raise self.failure(f"select_surface {surface}: {resp.message}")
        self.say(f"surface: {resp.message}")

        def moved():
            m = self._positions.get(surface)
            stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec if m else 0
            return m if stamp >= since_ns else None

        try:  # published before the answer, but on another topic: it may come a bit later
            m = wait_until(moved, 2.0, "", poll_s=0.02)
            self.stage[surface] = {"x_m": m.point.x, "y_m": m.point.y}
        except TimeoutError:
            self.stage.pop(surface, None)  # a stage that does not publish its position

    def move_xy(self, x_m: float, y_m: float) -> None:
        """Move the stage laterally to (x_m, y_m) (a map point); ``self.stage['soft']``."""
        req = MoveStage.Request(axes="xy", x_m=float(x_m), y_m=float(y_m), max_speed_m_per_s=1e-3)
        resp = self.wait(
            self.probe.move_srv.call_async(req), SELECT_TIMEOUT_S, "xy_stage stage/move"
        )
        if not resp.success:
            raise self.failure(f"xy_stage move to x={x_m:g}, y={y_m:g} m: {resp.message}")
        self.say(f"stage: {resp.message}")
        self.stage["soft"] = {"x_m": float(resp.x_m), "y_m": float(resp.y_m)}

    def learn(self, opts: SessionOptions, trajectory_id: str, on_report):
        """LearnTrajectory; progress comes from /nbvs/miic/iteration (reliable, depth 100).

        The action's feedback carries the same reports, but rclpy 7.1's action client was
        seen to drop the last feedback messages of a goal, so the topic is what we print.
        """
        goal = LearnTrajectory.Goal(
            session_id=opts.session_id,
            trajectory_id=trajectory_id,
            surface="soft",
            max_iterations=opts.max_iterations,
            target_e2_percent=opts.target_e2_percent,
        )
        if opts.initial_input is not None:
            goal.initial_input = opts.initial_input
        shown: set[int] = set()
        lock = threading.Lock()

        def on_iteration(msg) -> None:
            with lock:
                if not msg.run_id.startswith(f"{opts.session_id}-") or msg.iteration in shown:
                    return
                shown.add(msg.iteration)
            on_report(msg)

        sub = self.node.create_subscription(
            IterationReport, Topics.ITERATION, on_iteration, EVENT_QOS.profile()
        )
        try:
            result = self._learn(goal, opts)
            # The result can overtake the last report on the other topic: wait for it briefly,
            # then show any report still missing from the result's history.
            try:
                wait_until(
                    lambda: all(r.iteration in shown for r in result.history), 2.0, "", poll_s=0.02
                )
            except TimeoutError:
                pass  # shown from the result below
            for r in result.history:
                on_iteration(r)
            return result
        finally:
            self.node.destroy_subscription(sub)

    def _learn(self, goal, opts: SessionOptions):
        return self._action(
            self.learn_client, goal, opts.step_timeout_s, "miic_learner", "learning"
        )

    def _action(self, client, goal, timeout_s: float, node: str, step: str):
        """Send ``goal``, wait for its result (with liveness checks), fail with a clear line."""
        gh = self.wait(client.send_goal_async(goal), 30.0, f"{node} goal")
        if not gh.accepted:
            raise self.failure(f"{node} refused the {step} goal (is it active?)")
        self._inflight = gh
        res = self.wait(gh.get_result_async(), timeout_s, f"{node} {step}")
        self._inflight = None
        if not res.result.success:
            raise self.failure(f"{node}: {res.result.message}")
        self.say(f"{step}: {res.result.message}")
        return res.result

    def execute(self, run_id: str, surface: str, waveform, opts: SessionOptions):
        goal = ExecuteWaveform.Goal(
            run_id=run_id, surface=surface, waveform=waveform, preroll_s=opts.preroll_s, ramp_s=0.1
        )
        return self._action(
            self.exec_client, goal, opts.step_timeout_s, "z_piezo_driver", "hard reference"
        )

    def estimate(self, opts: SessionOptions, soft: str, hard: str):
        req = EstimateCompliance.Request(
            session_id=opts.session_id,
            soft_run_id=soft,
            hard_run_id=hard,
            order=opts.order,
            method=opts.method,
        )
        resp = self.wait(self.estimate_srv.call_async(req), 120.0, "compliance_estimator")
        if not resp.success:
            raise self.failure(f"compliance_estimator: {resp.message}")
        self.say(f"estimate: {resp.message}")
        return resp

    def run(self, opts: SessionOptions, on_report) -> dict:
        """The whole session; returns the JSON-ready summary.

        On any failure (a dead node, a timeout, Ctrl-C) the goal in flight is cancelled (the
        driver ramps down) and an open bag gets an ``end`` event carrying the error.
        """
        if opts.calibrate_only:
            return self.run_calibration(opts)
        t0 = time.monotonic()
        bag = self.bag = ""
        try:
            self.wait_ready(probe=opts.calibrate or opts.approach, move=opts.position_m is not None)
            if opts.trajectory_request is not None:
                check_against_graph(self, opts.trajectory_request, opts.force_preload)
            for name in LIFECYCLE_NODES:
                self.activate(name)
            self.wait_streams()
            rig = self.rig_info()
            bag = self.recorder.start(
                opts.session_id,
                {
                    "max_iterations": opts.max_iterations,
                    "target_e2_percent": opts.target_e2_percent,
                    "order": opts.order,
                    "method": opts.method,
                    "preroll_s": opts.preroll_s,
                    # asked for (None = the trajectory_server's parameter); what ran is the
                    # latched /nbvs/trajectory and the end event's summary["trajectory"]
                    "trajectory_request": opts.trajectory_request,
                    "force_preload": opts.force_preload,
                    "calibrate": opts.calibrate,
                    "approach": opts.approach,
                    **_map_options(opts),
                },
                required=opts.record,
            )
            self.bag = bag
            self.recorder.publish_rig_parameters(opts.session_id, opts.spec.cutoff_hz)
            traj = self.generate(opts.spec)
            approach = None
            probe = opts.calibrate or opts.approach
            if opts.calibrate:
                self.calibration = self.probe.calibrate(opts.session_id)
                self.probe.apply(self.calibration)
                # the bag's last /nbvs/rig_parameters is the calibration the runs used
                self.recorder.publish_rig_parameters(opts.session_id, opts.spec.cutoff_hz)
            if opts.position_m is not None:
                self.move_xy(*opts.position_m)
            else:
                self.select("soft")
            if probe:
                where = "soft" if opts.position_m is None else ""
                approach = self.probe.approach(opts.session_id, traj_preload(traj), where)
                # The approach proved the surface and the preload in reach; the loading is
                # the piezo's: the stage goes back to just off the contact point, so the
                # learner's static hold (0 V upwards) finds contact itself, as on a rig in
                # contact at 0 V (a soft sample held at the preload at 0 V leaves the piezo
                # too little range below it: seen, -10.3 V; and the contact point of a
                # Hertz loading is estimated a few nm late: seen, 10.7 nm and -10.9 V).
                approach["hold_z_m"] = self.probe.move_z(approach["contact_z_m"] - HOLD_CLEARANCE_M)
            learned = self.learn(opts, traj.waveform_id, on_report)
            self.learned_input = learned.learned_input
            self.probe.change_surface(opts.session_id, "hard")
            hard_id = f"{opts.session_id}-replay-hard"
            self.execute(hard_id, "hard", learned.learned_input, opts)
            est = self.estimate(opts, learned.best_run_id, hard_id)
            if probe:
                self.probe.withdraw(opts.session_id)
        except BaseException as exc:
            self._abandon(opts.session_id, bag, exc, withdraw=opts.calibrate or opts.approach)
            raise
        result = {"ok": True, **summary(opts, learned, est, hard_id, time.monotonic() - t0)}
        result["trajectory"] = trajectory_record(traj)
        result["stage"] = dict(self.stage)
        result["rig"] = rig
        if self.calibration is not None:
            result["calibration"] = {**self.calibration, "applied": True}
        if approach is not None:
            result["approach"] = approach
        result["bag"] = bag
        if bag:
            st = self.recorder.stop(opts.session_id, result)
            result["bag_messages"] = st.get("messages", 0)
            result["bag_incomplete"] = st.get("incomplete", [])
        return result

    def run_calibration(self, opts: SessionOptions) -> dict:
        """``nbvs calibrate``: hard reference -> approach -> sensitivity -> withdraw ->
        thermal tune, recorded in its own bag; applied to the sensor when asked."""
        t0 = time.monotonic()
        bag = self.bag = ""
        try:
            self.wait_ready(probe=True)
            for name in LIFECYCLE_NODES:
                self.activate(name)
            rig = self.rig_info()
            bag = self.recorder.start(
                opts.session_id, {"calibrate_only": True}, required=opts.record
            )
            self.bag = bag
            self.recorder.publish_rig_parameters(opts.session_id, opts.spec.cutoff_hz)
            self.calibration = self.probe.calibrate(opts.session_id)
            if opts.apply_calibration:
                self.probe.apply(self.calibration)
                self.recorder.publish_rig_parameters(opts.session_id, opts.spec.cutoff_hz)
        except BaseException as exc:
            self._abandon(opts.session_id, bag, exc, withdraw=True)
            raise
        result = {
            "ok": True,
            "session_id": opts.session_id,
            "kind": "calibration",
            "calibration": {**self.calibration, "applied": opts.apply_calibration},
            "stage": dict(self.stage),
            "rig": rig,
            "bag": bag,
            "wall_time_s": time.monotonic() - t0,
        }
        if bag:
            st = self.recorder.stop(opts.session_id, result)
            result["bag_messages"] = st.get("messages", 0)
            result["bag_incomplete"] = st.get("incomplete", [])
        return result

    def _abandon(
        self, session_id: str, bag: str, exc: BaseException, withdraw: bool = False
    ) -> None:
        """Best effort after a failure: cancel the goal in flight, withdraw the tip (when
        the session approached it), close the bag.

        The ``end`` event carries the error.  It is volatile and dies with this process if
        unacknowledged, and the graph may be stopped right after: wait (bounded, without
        liveness checks - a node is dead already) until the recorder has it and, briefly,
        until it reports the bag closed.
        """
        gh, self._inflight = self._inflight, None
        if gh is not None:  # fire and forget: the action server may be the node that died
            try:
                gh.cancel_goal_async()
            except Exception:  # noqa: BLE001 - the session is failing already
                pass
        if withdraw:
            self._withdraw_after_failure(session_id, exc)
        if not bag or (isinstance(exc, NodeDied) and "recorder" in exc.nodes):
            return  # nothing to close, or nobody left to close it (the bag stays unclosed)
        error = session_error_text(exc)
        try:
            self.recorder.event(
                "end",
                session_id,
                summary={
                    "ok": False,
                    "session_id": session_id,
                    "error": error,
                    **error_fields(error),
                },
            )
            self.recorder.pub_session.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
            self.recorder.wait_closed(session_id, CLOSE_WAIT_S)
        except Exception:  # noqa: BLE001 - a dead recorder, a timeout: the failure stands
            pass

    def _withdraw_after_failure(self, session_id: str, exc: BaseException) -> None:
        """Lift the tip after a failure, without liveness checks (a node is dead already);
        when probe_controller or the stage is gone, the stage node's own shutdown parks z."""
        self.withdrawn = False
        if isinstance(exc, NodeDied) and {"probe_controller", "xy_stage"} & set(exc.nodes):
            return
        try:
            client = self.probe.withdraw_client
            gone = _gone_watch(self.node, "probe_controller")
            sent = client.send_goal_async(Withdraw.Goal(session_id=session_id))
            gh = wait_future(
                sent, 3.0, "withdraw", check=lambda: sent.done() or gone(), poll_s=0.25
            )
            if gh.accepted:
                result = gh.get_result_async()
                res = wait_future(
                    result,
                    WITHDRAW_WAIT_S,
                    "withdraw",
                    check=lambda: result.done() or gone(),
                    poll_s=0.25,
                )
                self.withdrawn = bool(res.result.success)
                self.say(f"after the failure: {res.result.message}")
            else:
                self.say("after the failure: probe_controller refused the withdraw goal")
        except Exception as why:  # noqa: BLE001 - the failure stands; the stage parks at exit
            self.say(f"after the failure: withdraw did not complete ({why})")


def _gone_watch(
    node: Node,
    name: str,
    gone_after_s: float = GONE_AFTER_S,
    clock: Callable[[], float] = time.monotonic,
) -> Callable[[], None]:
    """A check that raises once node ``name`` has been missing from the graph for
    ``gone_after_s`` (s), as the session's liveness check counts a node gone.

    ``nbvs launch`` stops every node when one dies; an accepted withdraw then never answers
    (the session used to wait out WITHDRAW_WAIT_S for it).  A node stopped cleanly leaves
    the graph at once; one missing for a single poll is not taken as gone."""
    missing_since: list[float] = []

    def check() -> None:
        if name in node.get_node_names():
            missing_since.clear()
            return
        if not missing_since:
            missing_since.append(clock())
        elif clock() - missing_since[0] >= gone_after_s:
            raise SessionError(
                f"{name} left the graph; the tip stays where it is unless the stage node "
                "parks it as it stops (nbvs launch stops it with the rest)"
            )

    return check


#: How far off the approach's contact point the stage hands the loading to the piezo (m):
#: contact then comes ~2 V up the paper's 10 nm/V piezo, well inside the hold's staircase.
HOLD_CLEARANCE_M = 20e-9
#: After a failure: how long the session waits for probe_controller's withdraw (s): a run
#: whose learner died plays to its end first (the stage refuses moves during a run).
WITHDRAW_WAIT_S = 30.0
#: How long a session waits for the rig node's latched /nbvs/rig/info (s): it is published
#: at the rig node's start-up, so it is normally there at once; on a loaded 2-core machine
#: the latched sample once took over 3 s to arrive after discovery (the session JSON then
#: said backend 'unknown').  Only a rig node that never publishes it waits this long.
RIG_INFO_WAIT_S = 10.0
#: The longest select_surface: above xy_stage's longest manual confirm_timeout_s (3600 s);
#: a dead stage node is still noticed at once by the liveness checks.
SELECT_TIMEOUT_S = 3700.0
#: After a failure: how long to wait for the recorder to acknowledge the ``end`` event, and
#: then for it to report the bag closed (it drains incomplete runs up to its drain_s; the
#: graph's shutdown closes the bag otherwise, with the event in it).  Short: a dead recorder
#: never answers, and a session must still fail within seconds of a node's death.
ACK_TIMEOUT_S = 1.5
CLOSE_WAIT_S = 1.0
#: After a node answered a step with failure: how long the liveness check may take to name
#: a dead node as the cause (the graph check needs ~2 s to call a node gone).
CAUSE_WAIT_S = 3.0


def _map_options(opts: SessionOptions) -> dict:
    """The start event's options of a map point: bag group, position, warm start."""
    out: dict = {}
    if opts.bag_group:
        out["bag_group"] = opts.bag_group
    if opts.position_m is not None:
        out["position_m"] = [float(v) for v in opts.position_m]
        out["warm_start"] = opts.initial_input is not None
    return out


def session_error_text(exc: BaseException) -> str:
    """The one line a failed session reports (``interrupted`` for Ctrl-C / SIGTERM)."""
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted"
    return str(exc) or type(exc).__name__
