"""Lifecycle helpers shared by the managed nodes (z_piezo_driver, deflection_sensor)."""

from __future__ import annotations

from typing import Any


def guard_transitions(node: Any) -> None:
    """Answer an invalid ``change_state`` request with ``success = false``, not a dead node.

    rclpy 7.1's lifecycle service raises ``RCLError: Transition is not registered`` from the
    service callback when a transition is not valid in the present state (seen: two sessions
    configuring a fresh graph at once - the second "configure" arrives in state inactive);
    the exception ends the executor's spin and the node process with it.  The service object
    is rclpy's own (``_service_change_state``), so its callback is wrapped in place.
    """
    service = getattr(node, "_service_change_state", None)
    if service is None:  # built without the communication interface
        return
    inner = service.callback

    def change_state(request: Any, response: Any) -> Any:
        try:
            return inner(request, response)
        except Exception as exc:  # noqa: BLE001 - any refusal must leave the node running
            state = node._state_machine.current_state[1]
            node.get_logger().warning(
                f"refused lifecycle transition {request.transition.id} "
                f"{request.transition.label!r} in state {state!r}: {exc}"
            )
            response.success = False
            return response

    service.callback = change_state
