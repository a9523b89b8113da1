"""Service calls from test probes that survive a lost first response.

A client created just before its first call can lose the answer (FACTS.md): Fast DDS's
service waits 100 ms for the client's response reader to match and otherwise drops the
response, which happens on a loaded machine.  The session's graph client recovers the same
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


def lifecycle_transition(
    node: Any, target: str, transition_id: int, *, attempts: int = 3, timeout_s: float = 10.0
) -> bool:
    """ChangeState ``transition_id`` on lifecycle node ``target``; its ``success``.

    A lost answer is recovered by looking at the state: changed means the transition was
    made (success); unchanged means it was refused or never arrived, and the request is
    sent again (a refused one is refused again, so the answer is the same)."""
    from lifecycle_msgs.srv import ChangeState, GetState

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
                return bool(
                    wait_future(change.call_async(req), timeout_s, f"{target} change_state").success
                )
            except WaitTimeout:
                if state() != before:
                    return True
                if attempt == attempts - 1:
                    raise
        raise AssertionError("unreachable")
    finally:
        node.destroy_client(change)
        node.destroy_client(get)
