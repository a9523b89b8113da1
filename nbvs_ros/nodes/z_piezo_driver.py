"""z_piezo_driver: plays piezo waveforms (V) to the rig side; a lifecycle node.

configure: builds the :class:`~nbvs_ros.backends.rig_link.RigLink` (``backend`` parameter:
``sim``, the only value, = command blocks over DDS to the rig side, the ``sim_plant`` or the
``daq_rig`` node), whose outputs are the node's managed entities; cleanup destroys it.
activate: output enabled, goals accepted.  deactivate / shutdown / cancel: the output is
ramped to 0 V first, then disabled.  Action ``/nbvs/execute_waveform`` (ExecuteWaveform):
composes ramp + cyclic pre-roll + waveform + ramp-down
(:mod:`nbvs_ros.core.model.waveform`), checks voltage and slew limits *before* anything is
played (:func:`nbvs_ros.core.control.limits.check_limits` and
:meth:`ZPiezoDriver.check_run`: the step from the present output to the first sample, the
ramps in and out and the ramp a cancel would play) and streams it in blocks, with feedback.
"""

from __future__ import annotations

import math
import threading
from typing import Any

import numpy as np
from nbvs_msgs.action import ExecuteWaveform
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.lifecycle import Node as LifecycleNode
from rclpy.lifecycle import TransitionCallbackReturn

from ..backends.errors import BackendError
from ..backends.rig_link import BACKENDS, BackendCancelled, RigLink, RunInfo
from ..core.control.limits import LimitViolation, check_limits
from ..core.model.rig import Sampling
from ..core.model.waveform import compose_run, ramp_down
from ..graph import FEEDBACK_QOS, Topics
from ..ids import check_id
from ..msgconv import waveform_samples
from ..stream import split_blocks
from .actions import RESULT_TIMEOUT_S
from .defaults import DriverDefaults
from .guard import guarded_action
from .lifecycle import guard_transitions
from .params import Param, declare, field_param
from .runner import run_node

#: At shutdown: the longest wait (s) for the rig to acknowledge the final ramp (and for DDS
#: to deliver it); the ramp itself is always sent.
_D = DriverDefaults()
SHUTDOWN_ACK_S = 1.0

PARAMS = (
    Param("backend", _D.backend, "hardware backend", choices=BACKENDS, read_only=True),
    field_param(Sampling(), "sample_rate_Hz", "output sample rate", "Hz", 1.0, 1e8),
    Param("v_min", _D.v_min, "lowest drive voltage allowed", "V", -1000.0, 1000.0),
    Param("v_max", _D.v_max, "highest drive voltage allowed", "V", -1000.0, 1000.0),
    Param(
        "max_slew_v_per_s", _D.max_slew_v_per_s, "largest drive slew rate allowed", "V/s", 1.0, 1e12
    ),
    Param("block_samples", _D.block_samples, "samples per command block", min=16, max=1_000_000),
    Param(
        "window_blocks",
        _D.window_blocks,
        "blocks in flight before waiting for the rig",
        min=1,
        max=1000,
        read_only=True,
    ),
    Param(
        "ack_timeout_s", _D.ack_timeout_s, "rig silence after which a run fails", "s", 0.1, 600.0
    ),
    Param("ramp_down_s", _D.ramp_down_s, "ramp to 0 V after each run and on abort", "s", 0.0, 10.0),
    Param(
        "max_run_s",
        _D.max_run_s,
        "longest run (ramp + pre-roll + record) a goal may ask",
        "s",
        0.001,
        86400.0,
    ),
)


class ZPiezoDriver(LifecycleNode):
    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("z_piezo_driver", **node_kwargs)
        guard_transitions(self)
        self.p = declare(self, PARAMS)
        self.backend: RigLink | None = None
        self.run_params: dict = dict(self.p)  # the parameters of the run in progress
        self.busy = threading.Lock()
        self.abort = threading.Event()
        self.shutting_down = False
        self.group = ReentrantCallbackGroup()
        self.server = ActionServer(
            self,
            ExecuteWaveform,
            Topics.EXECUTE,
            self.execute,
            goal_callback=self.on_goal,
            cancel_callback=lambda _g: CancelResponse.ACCEPT,
            callback_group=self.group,
            result_timeout=RESULT_TIMEOUT_S,
            feedback_pub_qos_profile=FEEDBACK_QOS.profile(),
        )
        self.get_logger().info("unconfigured; configure + activate to enable the output")

    # -- lifecycle -------------------------------------------------------------------------
    def on_configure(self, state) -> TransitionCallbackReturn:
        self.backend = RigLink(self, window_blocks=self.p["window_blocks"])
        self.get_logger().info(f"configured with backend {self.p['backend']!r}")
        return super().on_configure(state)

    @property
    def output_enabled(self) -> bool:
        """Active (the backend's outputs are activated) and no stop requested."""
        return self.backend is not None and self.backend.enabled and not self.abort.is_set()

    def on_activate(self, state) -> TransitionCallbackReturn:
        self.abort.clear()  # only here: a stop request is never lost to a starting run
        self.get_logger().info("output enabled")
        return super().on_activate(state)

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self.stop_output("deactivated")  # ramps to 0 V while the output is still enabled
        return super().on_deactivate(state)

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        if self.backend is not None:
            self.backend.close()
            self.backend = None
        return super().on_cleanup(state)

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        self.before_shutdown()
        return super().on_shutdown(state)

    def before_shutdown(self) -> None:
        """SIGINT/SIGTERM (runner) or the lifecycle shutdown transition: output to 0 V.

        The final ramp is always played; its acknowledgement is waited for at most
        SHUTDOWN_ACK_S (the rig side is often going down too, e.g. the launcher was killed
        and every node got SIGTERM): shutdown ends within a few seconds, never 2 x ack_timeout_s.
        """
        self.shutting_down = True
        self.stop_output("shutting down")
        if self.backend is not None:  # let the final ramp reach the rig before exiting
            self.backend.flush(SHUTDOWN_ACK_S)

    def stop_output(self, why: str) -> None:
        """Abort a run in progress (it ramps down to 0 V itself) and wait for it to end."""
        self.abort.set()
        if self.backend is not None:
            self.backend.cancel()
        if self.busy.acquire(timeout=2 * self.p["ack_timeout_s"] + 2.0):
            self.busy.release()
        last = self.backend.last_output_V if self.backend is not None else 0.0
        self.get_logger().info(f"{why}: output idle at {last + 0.0:.3g} V")  # no "-0 V"

    def ramp_after_failure(self, run_id: str) -> None:
        """A run broke off mid-way: ramp the output from where it is to 0 V, unpaced."""
        backend = self.backend
        if backend is None or backend.last_output_V == 0.0:
            return
        last = backend.last_output_V
        p = self.run_params  # the run's rate and ramp, checked against the slew limit
        try:
            backend.emergency_ramp(ramp_down(last, p["sample_rate_hz"], p["ramp_down_s"]))
        except Exception as exc:  # noqa: BLE001 - report, the output state is what matters
            self.get_logger().error(f"ramp to 0 V after the failure failed: {exc}")
            return
        self.get_logger().warning(f"run {run_id} aborted at {last:.3g} V: output ramped to 0 V")

    # -- action ----------------------------------------------------------------------------
    def on_goal(self, goal) -> GoalResponse:
        if not self.output_enabled:
            self.get_logger().warning(f"refusing run {goal.run_id!r}: driver is not active")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    @guarded_action("execute_waveform", ExecuteWaveform.Result)
    def execute(self, handle):
        goal = handle.request
        result = ExecuteWaveform.Result(run_id=goal.run_id)
        with self.busy:
            if not self.output_enabled:  # deactivated or stopping since the goal was accepted
                result.message = "driver was deactivated before the run started"
                handle.abort()
                return result
            try:
                self.play(handle, goal, result)
            except Exception as exc:  # noqa: BLE001 - any failure: ramp down, report, abort
                result.success, result.message = False, str(exc)
                self.get_logger().error(f"run {goal.run_id}: {exc}")
                self.ramp_after_failure(goal.run_id)
                handle.abort()
                return result
        if result.message == "canceled":
            if handle.is_cancel_requested:
                handle.canceled()
            else:  # stopped by deactivate/shutdown, not by the client
                result.message = "stopped: the driver was deactivated or shut down"
                handle.abort()
        else:
            result.success = True
            handle.succeed()
        return result

    def check_run(self, samples: np.ndarray, n_ramp: int, n_tail: int, p: dict) -> None:
        """Refuse a composed run that would break a voltage or slew limit anywhere.

        Checked against ``max_slew_v_per_s``: the step from the present output
        (``backend.last_output_V``) to the first played sample, the ramp in (``n_ramp``
        samples), every step of the run, the ramp to 0 V after it (the last ``n_tail``), and
        the ramp to 0 V a cancel or a failure would play from any sample (its slope grows
        with the voltage it starts from, so the largest |sample| bounds them all).
        """
        rate, slew = p["sample_rate_hz"], p["max_slew_v_per_s"]
        check_limits(samples, p["v_min"], p["v_max"], math.inf, rate, periodic=False)
        present = self.backend.last_output_V if self.backend is not None else 0.0
        played = np.concatenate(([present], samples))
        steps_V_per_s = np.abs(np.diff(played)) * rate
        fast = np.flatnonzero(steps_V_per_s > slew)
        if fast.size:
            i = int(fast[0])  # the step into samples[i]
            first = float(samples[min(n_ramp, samples.size - 1)]) - present
            if i == 0:
                where = f"the step from the present output {present:.6g} V to the first sample"
                fix = (
                    f"raise ramp_s (>= {_ramp_needed_s(first, slew, rate):.3g} s)"
                    if n_ramp == 0
                    else "bring the output to 0 V first (the ramp in starts there)"
                )
            elif i <= n_ramp:  # up to the step from the ramp's end into the run
                where = "the ramp in"
                fix = f"raise ramp_s (>= {_ramp_needed_s(first, slew, rate):.3g} s)"
            elif i >= samples.size - n_tail:
                where = "the ramp to 0 V after the run"
                need_s = _ramp_needed_s(played[-n_tail - 1], slew, rate)
                fix = f"raise ramp_down_s (>= {need_s:.3g} s)"
            else:
                where = "the run"
                fix = "lower the trajectory cutoff/rms or raise the limit"
            raise LimitViolation(
                "max_slew_v_per_s",
                float(steps_V_per_s[i]),
                slew,
                i,
                f"{where} slews at {steps_V_per_s[i]:.6g} V/s (sample {i}, {played[i]:.6g} -> "
                f"{played[i + 1]:.6g} V), above max_slew_v_per_s = {slew:g} V/s; {fix}",
            )
        worst_V = float(np.max(np.abs(samples)))
        down = np.concatenate(([worst_V], ramp_down(worst_V, rate, p["ramp_down_s"])))
        down_V_per_s = float(np.max(np.abs(np.diff(down)))) * rate
        if down_V_per_s > slew:
            raise LimitViolation(
                "max_slew_v_per_s",
                down_V_per_s,
                slew,
                None,
                f"a cancel at {worst_V:.6g} V would ramp to 0 V at {down_V_per_s:.6g} V/s, above "
                f"max_slew_v_per_s = {slew:g} V/s; raise ramp_down_s "
                f"(>= {_ramp_needed_s(worst_V, slew, rate):.3g} s)",
            )

    def play(self, handle, goal, result) -> None:
        check_id(goal.run_id, "run_id")
        p = dict(self.p)  # one run, one set of limits: a parameter set mid-run waits for the next
        self.run_params = p
        rate = p["sample_rate_hz"]
        wf = goal.waveform
        if abs(wf.sample_rate_hz - rate) > 1e-9 * rate:
            raise ValueError(
                f"waveform {wf.waveform_id!r} is sampled at {wf.sample_rate_hz:g} "
                f"Hz, the driver runs at {rate:g} Hz; resample it"
            )
        n_wf = len(wf.samples)
        if n_wf == 0:
            raise ValueError(f"waveform {wf.waveform_id!r} has no samples; send the input to play")
        for name, value in (("ramp_s", goal.ramp_s), ("preroll_s", goal.preroll_s)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} = {value!r} must be a finite duration >= 0 s")
        run_s = goal.ramp_s + goal.preroll_s + n_wf / rate + p["ramp_down_s"]
        if run_s > p["max_run_s"]:  # checked before anything is allocated or played
            raise ValueError(
                f"run {goal.run_id} would last {run_s:.4g} s (ramp_s {goal.ramp_s:g} + preroll_s "
                f"{goal.preroll_s:g} + {n_wf / rate:.4g} s of waveform), above max_run_s = "
                f"{p['max_run_s']:g} s; shorten the goal or raise z_piezo_driver.max_run_s"
            )
        u = waveform_samples(wf)
        # The wrap-around step counts only when the waveform repeats (cyclic pre-roll).
        check_limits(
            u,
            p["v_min"],
            p["v_max"],
            p["max_slew_v_per_s"],
            rate,
            periodic=goal.preroll_s > 0,
        )
        run = compose_run(u, rate, preroll_s=goal.preroll_s, ramp_s=goal.ramp_s)
        tail = ramp_down(float(run.samples_V[-1]), rate, p["ramp_down_s"])
        samples = np.concatenate([run.samples_V, tail])
        self.check_run(samples, run.n_ramp, tail.size, p)
        start = run.n_ramp + run.n_preroll
        info = RunInfo(goal.run_id, rate, samples.size, start, run.n_record, goal.surface)
        backend = self.backend
        if backend is None:  # not configured: the action server exists only once it is
            raise ValueError("z_piezo_driver is not configured; configure and activate it")
        backend.begin_run(info)
        blocks = split_blocks(samples.size, p["block_samples"])
        timeout = p["ack_timeout_s"]
        fb = ExecuteWaveform.Feedback()
        for i, (a, b) in enumerate(blocks):
            stopped = handle.is_cancel_requested or self.abort.is_set()
            if not stopped:
                try:
                    backend.write(samples[a:b], a, i == len(blocks) - 1, timeout)
                except BackendCancelled:  # stop_output() woke a write waiting for the rig
                    stopped = True
            if stopped:
                # Finish the run with a paced ramp from the last played sample to 0 V.
                if self.shutting_down:
                    timeout = min(timeout, SHUTDOWN_ACK_S)
                down = ramp_down(backend.last_output_V, rate, p["ramp_down_s"])
                backend.write(down, a, True, timeout, final=True)  # cancel() cannot cut it
                backend.finish_run(timeout, final=True)
                result.message = "canceled"
                result.samples_played = a + down.size
                self.get_logger().warning(f"run {goal.run_id} stopped at sample {a}: ramped to 0 V")
                return
            if i % 10 == 0:
                fb.samples_played, fb.fraction_done = b, b / samples.size
                handle.publish_feedback(fb)
        surface = backend.finish_run(timeout)
        if goal.surface and surface != goal.surface:
            raise BackendError(
                f"run {goal.run_id} was meant for the {goal.surface} surface "
                f"but the rig is on {surface!r}; call /nbvs/select_surface"
            )
        result.record_start_index, result.record_length = start, run.n_record
        result.samples_played = samples.size
        result.message = (
            f"played {samples.size} samples ({samples.size / rate:.2f} s), "
            f"record {run.n_record} from sample {start}"
        )


def _ramp_needed_s(step_V: float, max_slew_V_per_s: float, sample_rate_Hz: float) -> float:
    """Shortest raised-cosine ramp over ``step_V`` within the slew limit (s), in whole samples:
    an n-sample ramp steps by at most pi/2 * |step_V| / n per sample."""
    n = math.ceil(math.pi / 2.0 * abs(float(step_V)) * sample_rate_Hz / max_slew_V_per_s)
    return max(n, 1) / sample_rate_Hz


def main() -> int:
    return run_node(ZPiezoDriver)


if __name__ == "__main__":
    raise SystemExit(main())
