"""Service calls from test probes that survive a lost first response.

A client created just before its first call can lose the answer (the founders' FACTS.md,
beside the checkout in ../shared): Fast DDS's service drops a response whose client reader
it has not matched yet ("client will not receive response"), which a loaded machine makes
likely.  The session's graph client recovers the same
way (``nbvs_ros.session.graph_client``); these are the test-side twins, so a probe that
talks to a freshly started node does not fail on a response that never came.
"""

from __future__ import annotations

from typing import Any

from nbvs_ros.waiting import WaitTimeout, wait_future


def call_answered(
    client: Any, request: Any, what: str, *, attempts: int = 4, timeout_s: float = 5.0
) -> Any:
    """An idempotent call (a query, a parameter set, a refused request), repeated when no
    answer comes within ``timeout_s``; the response.  The probe's node must be spun."""
    assert client.wait_for_service(timeout_sec=30.0), f"{what}: service not available"
    for attempt in range(attempts):
        try:
            return wait_future(client.call_async(request), timeout_s, what)
        except WaitTimeout:
            if attempt == attempts - 1:
                raise
    raise AssertionError("unreachable")


#: The primary state each lifecycle transition ends in (lifecycle_msgs Transition and State
#: ids): configure, cleanup, activate, deactivate, and the three shutdowns.
_GOAL_STATE = {1: 2, 2: 1, 3: 3, 4: 2, 5: 4, 6: 4, 7: 4}


def lifecycle_transition(
    node: Any, target: str, transition_id: int, *, attempts: int = 3, timeout_s: float = 10.0
) -> bool:
    """ChangeState ``transition_id`` on lifecycle node ``target``; whether it was made.

    A lost answer is recovered by looking at the state, as the session's graph client does:
    the transition's goal state means it was made; the state it started from means it was
    refused or never arrived, and the request is sent again (a refused one is refused
    again); any other state (an error path) means it failed.  A refusal of a repeated
    request counts as made when the node is in the goal state (the first was only slow)."""
    from lifecycle_msgs.srv import ChangeState, GetState

    goal = _GOAL_STATE[transition_id]
    change = node.create_client(ChangeState, f"/{target}/change_state")
    get = node.create_client(GetState, f"/{target}/get_state")
    try:

        def state() -> int:
            r = call_answered(get, GetState.Request(), f"{target} get_state")
            return int(r.current_state.id)

        assert change.wait_for_service(timeout_sec=30.0), f"{target} change_state missing"
        before = state()
        req = ChangeState.Request()
        req.transition.id = transition_id
        for attempt in range(attempts):
            try:
                ok = bool(
                    wait_future(change.call_async(req), timeout_s, f"{target} change_state").success
                )
            except WaitTimeout:
                now = state()
                if now != before:
                    return now == goal
                if attempt == attempts - 1:
                    raise
                continue
            # No transition leaves the primary state unchanged: from its goal state it is
            # invalid, so being there after a repeat proves nothing.
            return ok or (attempt > 0 and goal != before and state() == goal)
        raise AssertionError("unreachable")
    finally:
        node.destroy_client(change)
        node.destroy_client(get)
