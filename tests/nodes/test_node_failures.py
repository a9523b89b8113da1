"""Killing any node mid-session: the session fails fast naming it, nothing is left running,
and the piezo output ends ramped to 0 V."""

from __future__ import annotations

import re
import time

import pytest
from rclpy.node import Node

from nbvs_ros.launch import GRAPH_NODES
from nbvs_ros.session import SessionOptions
from tests.nodes.graph_helpers import Graph, pid_alive, run_session_in_thread

pytestmark = [pytest.mark.ros, pytest.mark.slow]
RAMPED = re.compile(r"ramped (from \S+ V )?to 0 V|output idle at 0 V")


@pytest.mark.parametrize("victim", GRAPH_NODES)
def test_killing_a_node_fails_the_session(victim, ros_context, executor, domain_id):
    node = Node("test_kill", context=ros_context)
    executor.add_node(node)
    graph = Graph(domain_id, node)
    try:
        th, box = run_session_in_thread(graph, SessionOptions(session_id=f"kill-{victim}"))
        deadline = time.monotonic() + 60
        while not box["reports"] and "error" not in box and time.monotonic() < deadline:
            time.sleep(0.05)
        assert box["reports"], f"learning never reported an iteration: {box.get('error')}"
        graph.kill(victim)
        t_kill = time.monotonic()
        th.join(timeout=15)
        assert not th.is_alive(), "the session did not notice the dead node"
        assert "error" in box, "the session succeeded with a dead node"
        assert victim in box["error"]
        assert box["error_t"] - t_kill < 5.0
    finally:
        graph.stop()
    left = [c.name for c in graph.group.children if pid_alive(c.popen.pid)]
    assert not left, f"left behind: {left}"
    # Whoever drove the piezo last brought it to 0 V (the driver, or the plant's watchdog /
    # shutdown when the driver itself was killed).
    witness = "sim_plant" if victim == "z_piezo_driver" else "z_piezo_driver"
    assert RAMPED.search(graph.log(witness)), graph.log(witness)[-2000:]
