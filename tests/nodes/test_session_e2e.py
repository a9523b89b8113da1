"""The whole NBVS session over DDS, every node in its own process, on an isolated domain."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.node import Node

from nbvs_ros.core.model.rig import TABLE_II_AVERAGE as TRUTH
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


def test_the_stage_position_of_every_run_is_in_the_json_and_the_bag(session):
    """xy_stage put the soft sample under the tip for learning and the hard reference for
    the replay: the session JSON says where (config/xy_stage.yaml), and the bag, read with
    rosbags, has the latched position before each run's first photodiode block."""
    from pathlib import Path

    import yaml
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from nbvs_ros.launch import default_config_dir

    result, _, _graph = session
    cfg = yaml.safe_load((default_config_dir() / "xy_stage.yaml").read_text())
    cfg = cfg["xy_stage"]["ros__parameters"]
    where = {s: {"x_m": cfg[f"{s}_x_m"], "y_m": cfg[f"{s}_y_m"]} for s in ("soft", "hard")}
    assert result["stage"] == where
    positions: list[tuple[int, str, float, float]] = []
    first_block: dict[str, int] = {}
    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([Path(result["bag"])], default_typestore=store) as reader:
        for conn, t, raw in reader.messages():
            if conn.topic == "/nbvs/stage/position":
                m = reader.deserialize(raw, conn.msgtype)
                positions.append((t, m.header.frame_id, m.point.x, m.point.y))
            elif conn.topic == "/nbvs/raw/photodiode":
                m = reader.deserialize(raw, conn.msgtype)
                first_block.setdefault(m.run_id, t)
    assert [(s, x, y) for _t, s, x, y in positions] == [
        (s, where[s]["x_m"], where[s]["y_m"]) for s in ("soft", "hard")
    ]
    runs = [r["run_id"] for r in result["miic"]["iterations"]] + [result["hard_run_id"]]
    for run in runs:
        before = [s for t, s, _x, _y in positions if t < first_block[run]]
        expect = "hard" if run == result["hard_run_id"] else "soft"
        assert before and before[-1] == expect, (run, positions, first_block[run])
