"""Fault injection on a running graph: a node frozen by SIGSTOP mid-session.

A frozen process is worse than a dead one: its DDS participant stays alive, so nothing in
the graph says it is gone.  The session must still fail within its timeouts, name the node
that stopped answering, ramp the piezo to 0 V, and leave no process behind.
"""

from __future__ import annotations

import os
import signal
import time

import pytest
from rclpy.node import Node

from nbvs_ros.msgconv import trajectory_spec
from nbvs_ros.session import SessionOptions
from tests.helpers.services import call_answered, lifecycle_transition
from tests.nodes.graph_helpers import Graph, run_session_in_thread

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.fault]

#: victim -> what the session's error must name, and the longest it may take to say so (s):
#: the driver's ack timeout (5 s) for the plant, the learner's force wait (10 s) for the
#: sensor, plus scheduling slack on a loaded 2-core machine.
CASES = {
    "sim_plant": ("sim_plant", 20.0),
    "deflection_sensor": ("deflection_sensor", 30.0),
}


@pytest.mark.parametrize("victim", sorted(CASES))
def test_sigstop_of_a_node_fails_the_session(
    victim, ros_context, executor, domain_id, fault_ledger
):
    named, limit_s = CASES[victim]
    node = Node("test_sigstop", context=ros_context)
    executor.add_node(node)
    graph = Graph(domain_id, node)
    pid = graph.child(victim).popen.pid
    with fault_ledger.inject("sigstop", victim):
        try:
            # A 1 s trajectory: no fit number is asserted here (the paper's 6 s is for the
            # fit tests).
            opts = SessionOptions(session_id=f"stop-{victim}", spec=trajectory_spec(duration_s=1.0))
            th, box = run_session_in_thread(graph, opts)
            deadline = time.monotonic() + 90
            while not box["reports"] and "error" not in box and time.monotonic() < deadline:
                time.sleep(0.05)
            assert box["reports"], f"learning never reported an iteration: {box.get('error')}"
            os.kill(pid, signal.SIGSTOP)
            t_stop = time.monotonic()
            th.join(timeout=limit_s + 10)
            assert not th.is_alive(), "the session hangs on a frozen node"
            assert "error" in box, "the session succeeded with a frozen node"
            assert named in box["error"], box["error"]
            assert box["error_t"] - t_stop < limit_s, box["error_t"] - t_stop
        finally:
            os.kill(pid, signal.SIGCONT)
            codes = graph.stop()
        # Every process of the graph is gone (SIGINT, or the stop escalation for the one
        # that was frozen), and the driver left its output at 0 V.
        for c in graph.group.children:
            with pytest.raises(ProcessLookupError):
                os.killpg(c.popen.pid, 0)
        assert codes, "no process was started"
        driver = graph.log("z_piezo_driver")
        assert "output idle at 0 V" in driver, driver[-1500:]


@pytest.mark.parametrize("name", ["deflection_sensor", "z_piezo_driver"])
def test_invalid_lifecycle_transition_is_refused_not_fatal(
    name, ros_context, executor, processes, fault_ledger
):
    """A second `configure` (state inactive) - what two sessions activating one fresh graph
    send - is answered success = false; the node keeps running and can still be activated."""
    from lifecycle_msgs.msg import State, Transition
    from lifecycle_msgs.srv import GetState

    from nbvs_ros.launch import default_config_dir, node_argv

    processes.start(name, node_argv(name, default_config_dir()))
    node = Node("lifecycle_probe", context=ros_context)
    executor.add_node(node)
    get = node.create_client(GetState, f"/{name}/get_state")

    def transition(tid: int) -> bool:
        return lifecycle_transition(node, name, tid)

    with fault_ledger.inject("hostile_request", f"{name} configure twice"):
        assert transition(Transition.TRANSITION_CONFIGURE)
        assert not transition(Transition.TRANSITION_CONFIGURE)  # invalid in inactive
        time.sleep(0.5)
        assert processes.first_dead() is None, processes.first_dead().lines[-10:]
        assert transition(Transition.TRANSITION_ACTIVATE)
        state = call_answered(get, GetState.Request(), "get_state")
        assert state.current_state.id == State.PRIMARY_STATE_ACTIVE
