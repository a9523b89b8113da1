"""Waiting on a running graph: service calls, lifecycle activation, stream links, parameters.

Every wait polls ``check_alive`` (a dead node process, a node gone from the graph), so a
session fails within about a second with a message naming the node.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python

from ..graph import STREAM_LINKS
from ..waiting import wait_future, wait_until
from .options import SessionError

ROS_INTERNAL_PARAMETERS = ("use_sim_time", "start_type_description_service")


class GraphClient:
    """Calls into a running graph from a node spun elsewhere, with liveness checks."""

    def __init__(
        self, node: Node, check_alive: Callable[[], None], say: Callable[[str], None] = print
    ) -> None:
        self.node = node
        self.check_alive = check_alive
        self.say = say

    def has_recorder(self) -> bool:
        return "recorder" in self.node.get_node_names()

    def wait(self, future, timeout_s: float, what: str):
        return wait_future(
            future, timeout_s, what, error=SessionError, check=self.check_alive, poll_s=0.2
        )

    def wait_streams(self, timeout_s: float = 30.0) -> None:
        """Wait until every block stream is connected end to end (after activation)."""
        pending = {
            f"{topic} ({', '.join(sorted(pubs))} -> {', '.join(sorted(subs))})": (
                lambda t=topic, p=pubs, s=subs: self._linked(t, p, s)
            )
            for topic, (pubs, subs) in STREAM_LINKS.items()
        }
        self._wait_all(pending, timeout_s)
        # Endpoint discovery reaches every participant at slightly different times: a short
        # settle keeps the first blocks of the first run from racing the last matches.
        time.sleep(0.5)

    def _wait_all(self, pending: dict, timeout_s: float) -> None:
        def all_ready() -> bool:
            for name in [k for k, ready in pending.items() if ready()]:
                del pending[name]
            return not pending

        wait_until(
            all_ready,
            timeout_s,
            lambda: f"graph not ready after {timeout_s:g} s; missing: {', '.join(pending)}",
            error=SessionError,
            check=self.check_alive,
        )

    def _linked(self, topic: str, pubs: set[str], subs: set[str]) -> bool:
        if self.has_recorder():
            subs = subs | {"recorder"}
        have_p = {i.node_name for i in self.node.get_publishers_info_by_topic(topic)}
        have_s = {i.node_name for i in self.node.get_subscriptions_info_by_topic(topic)}
        if "sim_plant" in pubs | subs and "sim_plant" not in have_p | have_s:
            # A real rig: whatever node drives the DAQ stands in for the simulated plant.
            pubs, subs = pubs - {"sim_plant"}, subs - {"sim_plant"}
            return (subs <= have_s) and (pubs <= have_p) and bool(have_p) and bool(have_s)
        return pubs <= have_p and subs <= have_s

    def call(self, client, request, what: str, timeout_s: float = 3.0, attempts: int = 4):
        """An idempotent service call, repeated when no answer comes.

        A client created just before its first call can lose the response: the server may
        answer before it has matched the client's response reader.  Repeating is safe for
        queries (get_state, list/get parameters).
        """
        wait_until(
            client.service_is_ready,
            30.0,
            f"{what}: service not available",
            error=SessionError,
            check=self.check_alive,
            poll_s=0.05,
        )
        for attempt in range(attempts):
            try:
                return self.wait(client.call_async(request), timeout_s, what)
            except SessionError:
                if attempt == attempts - 1:
                    raise
        raise AssertionError("unreachable")

    def activate(self, name: str) -> None:
        """Bring lifecycle node ``name`` to ACTIVE (configure first if needed).

        Each transition is followed by a fresh get_state, so a lost transition response is
        recovered by looking at the state instead of repeating the (non-idempotent) request.
        """
        get = self.node.create_client(GetState, f"/{name}/get_state")
        change = self.node.create_client(ChangeState, f"/{name}/change_state")
        nxt = {
            State.PRIMARY_STATE_UNCONFIGURED: Transition.TRANSITION_CONFIGURE,
            State.PRIMARY_STATE_INACTIVE: Transition.TRANSITION_ACTIVATE,
        }
        try:
            for _ in range(6):
                state = self.call(get, GetState.Request(), f"{name} get_state").current_state
                if state.id == State.PRIMARY_STATE_ACTIVE:
                    return
                if state.id not in nxt:
                    raise SessionError(f"{name} is in lifecycle state {state.label!r}; restart it")
                req = ChangeState.Request()
                req.transition.id = nxt[state.id]
                try:
                    ok = self.call(
                        change,
                        req,
                        f"{name} transition {req.transition.id}",
                        timeout_s=10.0,
                        attempts=1,
                    )
                except SessionError:
                    continue  # no answer: look at the state again
                if not ok.success:
                    now = self.call(get, GetState.Request(), f"{name} get_state").current_state
                    if now.id == state.id:  # refused in this very state: a real failure
                        raise SessionError(
                            f"{name} refused lifecycle transition {req.transition.id} (see its log)"
                        )
                    # Another client moved the node meanwhile (e.g. a second session
                    # activating the same graph): carry on from the new state.
            raise SessionError(f"{name} did not become active")
        finally:
            self.node.destroy_client(get)
            self.node.destroy_client(change)

    def node_parameters(self, name: str) -> dict:
        lst = self.node.create_client(ListParameters, f"/{name}/list_parameters")
        get = self.node.create_client(GetParameters, f"/{name}/get_parameters")
        try:
            names = self.call(lst, ListParameters.Request(), f"{name} list_parameters").result.names
            names = [n for n in names if n not in ROS_INTERNAL_PARAMETERS]
            vals = self.call(
                get, GetParameters.Request(names=names), f"{name} get_parameters"
            ).values
            return {n: parameter_value_to_python(v) for n, v in zip(names, vals, strict=True)}
        finally:
            self.node.destroy_client(lst)
            self.node.destroy_client(get)
