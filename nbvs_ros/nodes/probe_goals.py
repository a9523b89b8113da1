"""Goal arbitration of probe_controller: one probe goal at a time, none during a session step.

The four probe actions share the stage and the rig.  An exclusive goal (approach, ramp,
thermal tune) is refused while another probe goal runs or is accepted, while the learner
learns or the driver plays a run (:class:`~nbvs_ros.nodes.busy.BusyWatcher`) and while the
node shuts down; it reserves the rig from its acceptance on (its execute callback takes the
lock only later, and a second goal accepted in between would run right after it: a second
approach pressing on from the first's setpoint as if that were free).  A withdraw is never
refused for a session in progress (it is what a failing session calls); it waits for a probe
goal in progress to end.  A goal body's :class:`~nbvs_ros.core.control.probe.ProbeError` (or
any ValueError: a refused id or config) aborts the goal with its one-line message; a
:class:`~nbvs_ros.core.control.probe.ProbeCancelled` cancels it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from rclpy.action import CancelResponse, GoalResponse
from rclpy.node import Node

from ..core.control.probe import ProbeCancelled
from ..graph import FEEDBACK_QOS
from .actions import RESULT_TIMEOUT_S
from .busy import BusyWatcher

#: How long a withdraw waits for another probe goal to end (s).
GOAL_END_WAIT_S = 15.0
#: How long a shutdown waits for the goal in progress to end (s).
SHUTDOWN_WAIT_S = 10.0
#: A goal body: ``body(goal, result, handle)`` fills ``result`` (message included).
Body = Callable[[Any, Any, Any], None]


class ProbeGoals:
    """The lock, reservation and outcome of probe_controller's goals."""

    def __init__(self, node: Node, busy: BusyWatcher, group: Any) -> None:
        self.node, self.busy, self.group = node, busy, group
        self.lock = threading.Lock()  # held by the goal in progress
        self.gate = threading.Lock()  # makes refuse-or-reserve one step
        self.reserved = False
        self.stopping = threading.Event()
        self.handle: Any = None  # the goal in progress

    def options(self, exclusive: bool) -> dict[str, Any]:
        """ActionServer keywords: the goal gate, cancel always accepted, our feedback QoS."""

        def on_goal(goal: Any) -> GoalResponse:
            with self.gate:
                why = self.refusal(exclusive)
                if not why and exclusive:
                    self.reserved = True
            if why:
                self.node.get_logger().warning(f"refusing a {type(goal).__name__}: {why}")
                return GoalResponse.REJECT
            return GoalResponse.ACCEPT

        return {
            "goal_callback": on_goal,
            "cancel_callback": lambda _g: CancelResponse.ACCEPT,
            "callback_group": self.group,
            "result_timeout": RESULT_TIMEOUT_S,
            "feedback_pub_qos_profile": FEEDBACK_QOS.profile(),
        }

    def refusal(self, exclusive: bool) -> str:
        """Why a goal must be refused now ("" = accept)."""
        if self.stopping.is_set():
            return "probe_controller is shutting down"
        if not exclusive:
            return ""
        busy = self.busy.short_names()
        if busy:
            return (
                f"a session step is using the rig ({', '.join(busy)} in progress); wait for "
                "it to finish or cancel it"
            )
        if self.lock.locked() or self.reserved:
            return "another probe goal is in progress; wait for it or cancel it"
        return ""

    def check(self) -> None:
        """Raise ProbeCancelled if the node is shutting down or the goal was cancelled."""
        if self.stopping.is_set():
            raise ProbeCancelled("probe_controller is shutting down")
        if self.handle is not None and self.handle.is_cancel_requested:
            raise ProbeCancelled("cancelled")

    def cancelled(self) -> bool:
        """:meth:`check` as the core procedures' ``cancelled`` (it raises with the reason)."""
        self.check()
        return False

    def shutdown(self) -> None:
        """Refuse new goals; give the one in progress time to end."""
        self.stopping.set()
        if self.lock.acquire(timeout=SHUTDOWN_WAIT_S):
            self.lock.release()

    def run_exclusive(self, handle: Any, result: Any, body: Body) -> Any:
        """:meth:`run` under the lock; the goal's reservation ends with it."""
        try:
            with self.lock:
                return self.run(handle, result, body)
        finally:
            self.reserved = False

    def run_after_others(self, handle: Any, result: Any, body: Body) -> Any:
        """:meth:`run` once the goal in progress has ended (at most GOAL_END_WAIT_S)."""
        deadline = time.monotonic() + GOAL_END_WAIT_S
        while not self.lock.acquire(timeout=0.1):
            if time.monotonic() > deadline or handle.is_cancel_requested:
                result.success, result.message = False, "another probe goal did not end"
                handle.abort()
                return result
        try:
            return self.run(handle, result, body)
        finally:
            self.lock.release()

    def run(self, handle: Any, result: Any, body: Body) -> Any:
        """Run ``body(goal, result, handle)``; a ProbeError/cancel becomes the outcome."""
        log = self.node.get_logger()
        self.handle = handle
        try:
            body(handle.request, result, handle)
        except ProbeCancelled as exc:
            result.success, result.message = False, str(exc)
            log.warning(result.message)
            if handle.is_cancel_requested:
                handle.canceled()
            else:
                handle.abort()
            return result
        except ValueError as exc:  # ProbeError, a refused id or config
            result.success, result.message = False, str(exc)
            log.error(result.message)
            handle.abort()
            return result
        finally:
            self.handle = None
        result.success = True
        log.info(result.message)
        handle.succeed()
        return result
