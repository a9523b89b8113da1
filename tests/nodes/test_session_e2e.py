"""The whole NBVS session over DDS, every node in its own process, on an isolated domain."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.node import Node

from nbvs_ros.core.rig import TABLE_II_AVERAGE as TRUTH
from nbvs_ros.session import SessionOptions
from tests.nodes.graph_helpers import Graph, pid_alive

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.fixture(scope="module")
def session(request):
    # Module scope: one graph, one session; fixtures of function scope are built by hand.
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import MultiThreadedExecutor

    from nbvs_ros.procs import allocate_domain_id

    lease = allocate_domain_id()
    ctx = Context()
    rclpy.init(context=ctx, domain_id=lease.domain_id)
    node = Node("test_session", context=ctx)
    ex = MultiThreadedExecutor(num_threads=4, context=ctx)
    ex.add_node(node)
    import threading

    threading.Thread(target=ex.spin, daemon=True).start()
    from nbvs_msgs.msg import SignalBlock

    from nbvs_ros.graph import COMMAND_QOS, Topics
    from nbvs_ros.stream import block_data

    ends: dict[str, list[float]] = {}

    def on_command(msg) -> None:  # first and last commanded volts of every run
        x = block_data(msg)
        if msg.block_index == 0:
            ends[msg.run_id] = [float(x[0]), float("nan")]
        if msg.last:
            ends.setdefault(msg.run_id, [float("nan"), 0.0])[1] = float(x[-1])

    node.create_subscription(SignalBlock, Topics.COMMAND, on_command, COMMAND_QOS.profile())
    graph = Graph(lease.domain_id, node)
    graph.command_ends = ends
    reports = []
    try:
        opts = SessionOptions(session_id="e2e", max_iterations=6)
        result = graph.client.run(opts, reports.append)
        yield result, reports, graph
    finally:
        codes = graph.stop()
        pids = graph.pids()
        ex.shutdown(timeout_sec=2.0)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        lease.release()
        assert not [p for p in pids if pid_alive(p)], f"processes left behind: {codes}"


def test_tracking_by_iteration_5(session):
    result, reports, _ = session
    its = {r["iteration"]: r for r in result["miic"]["iterations"]}
    assert set(range(1, 6)) <= set(its)
    assert min(its[k]["e2_percent"] for k in range(1, 6)) <= 1.0
    assert min(its[k]["einf_percent"] for k in range(1, 6)) <= 3.0
    # Progress reached the client over DDS while learning, one report per iteration.
    assert [r.iteration for r in reports] == sorted(its)


def test_prony_within_3_percent_of_table_ii(session):
    result, _, _ = session
    p = result["prony"]
    assert result["order"] == 4
    np.testing.assert_allclose(p["J0"], TRUTH.J0_per_Pa, rtol=0.03)
    np.testing.assert_allclose(p["J"], TRUTH.J_per_Pa, rtol=0.03)
    np.testing.assert_allclose(p["tau"], TRUTH.tau_s, rtol=0.03)


def test_moduli_within_half_percent(session):
    result, _, _ = session
    assert result["instantaneous_modulus_Pa"] == pytest.approx(1 / 1.62e-6, rel=0.005)
    assert result["relaxed_modulus_Pa"] == pytest.approx(1 / 9.11e-6, rel=0.005)


def test_every_run_starts_and_ends_at_zero_volts(session):
    result, _, graph = session
    ends = graph.command_ends
    runs = [r["run_id"] for r in result["miic"]["iterations"]] + [result["hard_run_id"]]
    assert set(runs) <= set(ends), f"command streams seen: {sorted(ends)}"
    for run_id, (first, last) in ends.items():
        assert first == 0.0 and last == 0.0, f"{run_id}: starts at {first} V, ends at {last} V"
