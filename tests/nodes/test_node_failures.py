"""Killing any node mid-session: the session fails fast naming it, nothing is left running,
and the piezo output ends ramped to 0 V."""

from __future__ import annotations

import os
import re
import time

import pytest
from rclpy.node import Node

from nbvs_ros.graph import LAUNCHED_NODES
from nbvs_ros.session import SessionOptions
from tests.nodes.graph_helpers import Graph, run_session_in_thread

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.fault]


@pytest.mark.parametrize("victim", LAUNCHED_NODES)
def test_killing_a_node_fails_the_session(victim, ros_context, executor, domain_id, fault_ledger):
    with fault_ledger.inject("kill", victim):
        _kill_and_check(victim, ros_context, executor, domain_id)


def _kill_and_check(victim, ros_context, executor, domain_id):
    from nbvs_msgs.msg import SignalBlock

    from nbvs_ros.graph import COMMAND_QOS, Topics
    from nbvs_ros.stream import block_data

    node = Node("test_kill", context=ros_context)
    executor.add_node(node)
    last_volts: dict[str, float] = {}  # run id -> last commanded sample seen (V)
    node.create_subscription(
        SignalBlock,
        Topics.COMMAND,
        lambda m: last_volts.__setitem__(m.run_id, float(block_data(m)[-1])),
        COMMAND_QOS.profile(),
    )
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
        took = box["error_t"] - t_kill
        assert took < 5.0, f"noticed {took:.1f} s after the kill: {box['error']}"
    finally:
        codes = graph.stop()
    # Every survivor stopped cleanly on SIGINT (not killed by the escalation), and nothing of
    # any node's process group is left.
    assert codes.pop(victim) == -9
    unclean = {name: c for name, c in codes.items() if c != 0}
    assert not unclean, "; ".join(
        f"{n} exited {c}: {graph.log(n)[-600:]}" for n, c in unclean.items()
    )
    for c in graph.group.children:
        with pytest.raises(ProcessLookupError):
            os.killpg(c.popen.pid, 0)
    assert last_volts, "no command seen"
    cut = [run for run, v in last_volts.items() if v != 0.0]
    if victim == "z_piezo_driver":
        # The driver cannot ramp: a run it left mid-way is ramped down by the rig's side
        # (the plant's shutdown or watchdog); a driver killed between runs left 0 V anyway.
        plant = graph.log("sim_plant")
        for run in cut:
            if f"run {run}: playing" not in plant:
                # The plant never got the run's first block (the driver died with it
                # unacknowledged): its piezo stayed at the previous run's final 0 V.
                continue
            assert re.search(rf"run {run}\S*.*piezo ramped from \S+ V to 0 V", plant), plant
    else:
        # The driver ramped every run to 0 V, the one cut short included: seen on the command
        # topic, or - when the plant died with the final blocks unacknowledged, so DDS never
        # delivered them to this probe either - stated by the driver for that very run.  Its
        # commanded output at exit is 0 V.
        driver = graph.log("z_piezo_driver")
        assert "shutting down: output idle at 0 V" in driver, driver[-1500:]
        runs = list(last_volts)  # in the order first seen: the runs are played one by one
        for run in cut:
            if run == runs[-1]:
                # The last run: the driver's output at exit is its last commanded sample, and
                # it says 0 V (the run's final blocks, the ramp, can die unacknowledged with
                # the graph's stop before this probe gets them).
                continue
            assert re.search(
                rf"run {run} (aborted at|stopped at sample) .*ramped to 0 V", driver
            ), f"{last_volts}; driver log: {driver[-1500:]}"
