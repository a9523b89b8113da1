"""miic_learner: learns the piezo input that makes the measured force track a trajectory (Eq. 1).

Action ``/nbvs/learn_trajectory`` (LearnTrajectory).  The sequence is
:func:`nbvs_ros.core.control.measurement.learn_input` (static hold, then MIIC iterations); each run
is
played through the driver's ``/nbvs/execute_waveform`` action and its force is assembled from
``/nbvs/force`` blocks (gaps fail the run).  Feedback and ``/nbvs/miic/iteration`` carry one
IterationReport per iteration; a cancel stops between or inside runs (the driver ramps down).
The result carries the learned input (also latched on ``/nbvs/miic/learned_input``), the
history and the run ids.  A goal's ``initial_input`` (non-empty samples, the trajectory's
length and rate) is a warm start: MIIC's first iteration plays it instead of u_0 (the hold
still runs first: the contact check and the static gain).
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np
from nbvs_msgs.action import ExecuteWaveform, LearnTrajectory
from nbvs_msgs.msg import IterationReport, Waveform
from nbvs_msgs.srv import GetTrajectory
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node

from ..core.control.hold import hold_plan
from ..core.control.measurement import MeasurementCancelled, learn_input
from ..core.control.miic import IterationReport as CoreReport
from ..core.control.miic import MIICConfig, MIICDivergedError
from ..errors import NbvsError
from ..graph import FEEDBACK_QOS, ITERATION_QOS, LATCHED_QOS, Topics
from ..ids import check_id, check_session_id
from ..msgconv import input_waveform, report_message, waveform_samples
from ..stream import StreamError
from ..waiting import wait_future, wait_until
from .actions import RESULT_TIMEOUT_S
from .actions import SafeActionClient as ActionClient
from .collector import RunCollector
from .defaults import LearnerDefaults
from .guard import guarded_action
from .params import Param, declare
from .runner import run_node

_M = MIICConfig()
_LD = LearnerDefaults()
PARAMS = (
    Param("ratio_min", _M.ratio_min, "lower clip of |z_d/z_{k-1}| per bin", "", 1e-3, 1.0),
    Param("ratio_max", _M.ratio_max, "upper clip of |z_d/z_{k-1}| per bin", "", 1.0, 1e3),
    Param(
        "noise_floor_factor",
        _M.noise_floor_factor,
        "hold bins within this factor of the out-of-band noise floor",
        "",
        0.0,
        1e3,
    ),
    Param(
        "max_noise_probes",
        _M.max_noise_probes,
        "clipped steps before a noise bin is held",
        min=0,
        max=100,
    ),
    Param(
        "min_relative_improvement",
        _M.min_relative_improvement,
        "stalled when E2 improves by less than this fraction",
        "",
        0.0,
        1.0,
    ),
    Param("preroll_s", _LD.preroll_s, "cyclic pre-roll before each record", "s", 0.0, 60.0),
    Param("ramp_s", _LD.ramp_s, "ramp from 0 V to the first pre-roll sample", "s", 0.0, 10.0),
    Param(
        "hold_max_v", _LD.hold_max_v, "highest level of the static hold staircase", "V", 0.1, 1000.0
    ),
    Param("hold_levels", _LD.hold_levels, "levels of the static hold staircase", min=3, max=1000),
    Param("hold_step_s", _LD.hold_step_s, "duration of each hold level", "s", 0.001, 10.0),
    Param(
        "run_timeout_s",
        _LD.run_timeout_s,
        "longest a single run may take end to end",
        "s",
        1.0,
        3600.0,
    ),
)


class RunFailed(NbvsError, RuntimeError):
    """A run could not be played or measured; the message says which and why."""


class MIICLearner(Node):
    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("miic_learner", **node_kwargs)
        self.p = declare(self, PARAMS)
        self.group = ReentrantCallbackGroup()
        # Blocks must be handled one at a time, in order: their own exclusive group.
        self.force = RunCollector(
            self,
            Topics.FORCE,
            keep=4,
            only_expected=True,
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        self.driver = ActionClient(self, ExecuteWaveform, Topics.EXECUTE, callback_group=self.group)
        self.trajectories = self.create_client(
            GetTrajectory, Topics.GET_TRAJECTORY, callback_group=self.group
        )
        self.pub_iter = self.create_publisher(
            IterationReport, Topics.ITERATION, ITERATION_QOS.profile()
        )
        self.pub_input = self.create_publisher(
            Waveform, Topics.LEARNED_INPUT, LATCHED_QOS.profile()
        )
        self.server = ActionServer(
            self,
            LearnTrajectory,
            Topics.LEARN,
            self.execute,
            goal_callback=self.on_goal,
            cancel_callback=lambda _g: CancelResponse.ACCEPT,
            callback_group=self.group,
            result_timeout=RESULT_TIMEOUT_S,
            feedback_pub_qos_profile=FEEDBACK_QOS.profile(),
        )
        self.learning = threading.Lock()  # one learning goal at a time: they share the rig
        self.stopping = threading.Event()  # set on SIGINT/SIGTERM: every wait gives up
        self.get_logger().info("ready: /nbvs/learn_trajectory")

    def before_shutdown(self) -> None:
        """Make a running goal stop at once (it cancels its driver run, which ramps down)."""
        self.stopping.set()
        if self.learning.acquire(timeout=15.0):
            self.learning.release()

    def on_goal(self, goal) -> GoalResponse:
        if self.learning.locked():
            self.get_logger().warning(
                f"refusing learning goal of session {goal.session_id!r}: another one is running"
            )
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    # -- helpers that block the calling (action) thread; the executor runs the callbacks --
    def _check_stopping(self, what: str) -> None:
        if self.stopping.is_set():
            raise MeasurementCancelled(f"miic_learner shutting down during {what}")

    def _await(self, future, timeout_s: float, what: str):
        return wait_future(
            future, timeout_s, what, error=RunFailed, check=lambda: self._check_stopping(what)
        )

    def get_trajectory(self, traj_id: str) -> Waveform:
        if not self.trajectories.wait_for_service(timeout_sec=5.0):
            raise RunFailed("trajectory_server is not running (/nbvs/get_trajectory)")
        resp = self._await(
            self.trajectories.call_async(GetTrajectory.Request(waveform_id=traj_id)),
            10.0,
            "get_trajectory",
        )
        if not resp.success:
            raise RunFailed(resp.message)
        return resp.trajectory

    def play(
        self, u: np.ndarray, surface: str, run_id: str, preroll_s: float, handle, traj: Waveform
    ) -> np.ndarray:
        """Play ``u`` through the driver and return the force record (N) of the run."""
        if not self.driver.wait_for_server(timeout_sec=5.0):
            raise RunFailed("z_piezo_driver is not running (/nbvs/execute_waveform)")
        wf = input_waveform(run_id, u, traj.sample_rate_hz, traj.cutoff_hz)
        goal = ExecuteWaveform.Goal(
            run_id=run_id,
            surface=surface,
            waveform=wf,
            preroll_s=preroll_s,
            ramp_s=self.p["ramp_s"],
        )
        self.force.expect(run_id)
        timeout = self.p["run_timeout_s"]
        gh = self._await(self.driver.send_goal_async(goal), 10.0, f"run {run_id} goal")
        if not gh.accepted:
            raise RunFailed(
                f"z_piezo_driver refused run {run_id}: is it configured and active (lifecycle)?"
            )
        res_future = gh.get_result_async()

        def check() -> None:
            if handle.is_cancel_requested or self.stopping.is_set():
                gh.cancel_goal_async()  # the driver ramps the run down to 0 V
                try:  # let the ramp-down finish before reporting the cancel
                    wait_until(res_future.done, 2.0 if self.stopping.is_set() else 10.0, "")
                except TimeoutError:
                    pass
                raise MeasurementCancelled(f"cancelled during run {run_id}")

        def late(msg: str) -> RunFailed:
            gh.cancel_goal_async()
            return RunFailed(msg)

        wait_until(
            res_future.done,
            timeout,
            f"run {run_id} did not finish within {timeout:g} s",
            error=late,
            check=check,
        )
        result = res_future.result().result
        if not result.success:
            raise RunFailed(f"run {run_id} failed in z_piezo_driver: {result.message}")
        try:
            return self.force.wait(run_id, 10.0, abort=self.stopping.is_set).record()
        except StreamError as exc:
            raise RunFailed(f"force stream of run {run_id} from deflection_sensor: {exc}") from None

    # -- the action ------------------------------------------------------------------------
    @guarded_action("learn_trajectory", LearnTrajectory.Result)
    def execute(self, handle):
        with self.learning:
            return self._execute(handle)

    def _execute(self, handle):
        goal = handle.request
        result = LearnTrajectory.Result()
        session = goal.session_id or "session"
        try:
            check_session_id(session, "session_id")
            if goal.trajectory_id:
                check_id(goal.trajectory_id, "trajectory_id")
            traj = self.get_trajectory(goal.trajectory_id)
            zd = waveform_samples(traj)
            config = MIICConfig(
                cutoff_Hz=traj.cutoff_hz,
                sample_rate_Hz=traj.sample_rate_hz,
                ratio_min=self.p["ratio_min"],
                ratio_max=self.p["ratio_max"],
                noise_floor_factor=self.p["noise_floor_factor"],
                max_noise_probes=self.p["max_noise_probes"],
                max_iterations=max(1, goal.max_iterations),
                target_e2_percent=goal.target_e2_percent,
                min_relative_improvement=self.p["min_relative_improvement"],
            )
            surface = goal.surface or "soft"
            run_ids: dict[str, str] = {}
            last_u: dict[str, np.ndarray] = {}

            def play(u, surf, label):
                run_id = f"{session}-{label}-{surf}"
                run_ids[label] = run_id
                last_u[label] = u
                pre = 0.0 if label == "hold" else self.p["preroll_s"]
                return self.play(u, surf, run_id, pre, handle, traj)

            def on_report(r: CoreReport) -> None:
                label = f"it{r.iteration:02d}"
                msg = report_message(r, run_ids.get(label, ""), float(np.abs(last_u[label]).max()))
                result.history.append(msg)
                self.pub_iter.publish(msg)
                handle.publish_feedback(LearnTrajectory.Feedback(report=msg))
                self.get_logger().info(
                    f"iteration {r.iteration}: AC part E2 {r.e2_ac_percent:.3f} %, Einf "
                    f"{r.einf_ac_percent:.3f} % (whole signal: {r.e2_percent:.2f} / "
                    f"{r.einf_percent:.2f} %), guarded {r.guarded_bins} bins"
                )

            plan = hold_plan(
                self.p["hold_max_v"],
                self.p["hold_levels"],
                self.p["hold_step_s"],
                traj.sample_rate_hz,
            )
            warm = None
            if len(goal.initial_input.samples):
                warm = waveform_samples(goal.initial_input)
                rate = goal.initial_input.sample_rate_hz
                if abs(rate - traj.sample_rate_hz) > 1e-9 * traj.sample_rate_hz:
                    raise ValueError(
                        f"initial_input is sampled at {rate:g} Hz but trajectory "
                        f"{traj.waveform_id} at {traj.sample_rate_hz:g} Hz; give an input "
                        "learned on the same trajectory"
                    )
            learned = learn_input(
                play,
                zd,
                config,
                surface=surface,
                plan=plan,
                on_report=on_report,
                cancelled=lambda: handle.is_cancel_requested or self.stopping.is_set(),
                initial_input_V=warm,
            )
        except MeasurementCancelled as exc:
            result.success, result.message = False, str(exc)
            self.get_logger().warning(result.message)
            if handle.is_cancel_requested:
                handle.canceled()
            else:  # shutting down: not a client cancel
                handle.abort()
            return result
        except (RunFailed, MIICDivergedError, StreamError, ValueError) as exc:
            result.success, result.message = False, f"learning failed: {exc}"
            self.get_logger().error(result.message)
            handle.abort()
            return result
        best, best_label = learned.best_index, learned.best_label
        wf = input_waveform(
            f"{session}-learned",
            learned.learned_input_V,
            traj.sample_rate_hz,
            traj.cutoff_hz,
            {"trajectory_id": traj.waveform_id, "best_iteration": best + 1},
        )
        self.pub_input.publish(wf)
        result.success = True
        result.learned_input = wf
        result.run_ids = [run_ids[k] for k in learned.run_labels]
        result.best_run_id = run_ids[best_label]
        h = learned.history[best]
        result.message = (
            f"learned in {len(learned.history)} iterations ({learned.stop_reason}"
            + (", warm start" if warm is not None else "")
            + "); "
            f"best iteration {best + 1}: AC part E2 {h.e2_ac_percent:.3f} %, Einf "
            f"{h.einf_ac_percent:.3f} % (whole signal: {h.e2_percent:.3f} / "
            f"{h.einf_percent:.3f} %)"
        )
        self.get_logger().info(result.message)
        handle.succeed()
        return result


def main() -> int:
    return run_node(MIICLearner)


if __name__ == "__main__":
    raise SystemExit(main())
