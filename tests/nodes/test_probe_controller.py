"""probe_controller over DDS against the simulated rig: approach, withdraw after a failure.

An approach without a surface in its travel: the procedure's decision (the message, the
stage back where it started) below ROS in tests/core/test_approach.py, the session's side
(SessionError with that line) here, on nodes built in this process.

Truths: the simulated rig's geometry (sim_plant's ``surface_position_m``: how far the tip
starts above the surface) and its true lever (K_t, C_t) against the forces the controller
reports; the stage's latched position for where z went.
"""

from __future__ import annotations

import time

import pytest
from geometry_msgs.msg import PointStamped
from rclpy.node import Node

from nbvs_ros.graph import LATCHED_QOS, Topics
from nbvs_ros.io.rig_file import load_rig_file
from nbvs_ros.launch import default_config_dir
from nbvs_ros.msgconv import trajectory_spec
from nbvs_ros.session import SessionClient, SessionError, SessionOptions
from nbvs_ros.waiting import wait_until
from tests.nodes.graph_helpers import Graph, run_session_in_thread

pytestmark = [pytest.mark.ros, pytest.mark.slow]

RIG = default_config_dir() / "rigs" / "miscalibrated_rig.yaml"


def _positions(node) -> list[PointStamped]:
    seen: list[PointStamped] = []
    node.create_subscription(
        PointStamped, Topics.STAGE_POSITION, seen.append, LATCHED_QOS.profile()
    )
    return seen


def _graph(domain_id, node, **over):
    overrides = {k: dict(v) for k, v in load_rig_file(RIG).overrides.items()}
    for n, values in over.items():
        overrides.setdefault(n, {}).update(values)
    return Graph(domain_id, node, overrides=overrides)


def test_approach_from_1um_reaches_the_preload_within_20_percent(ros_context, executor, domain_id):
    node = Node("test_probe", context=ros_context)
    executor.add_node(node)
    graph = _graph(domain_id, node)
    try:
        c = graph.client
        c.wait_ready(probe=True)
        for name in ("deflection_sensor", "z_piezo_driver"):
            c.activate(name)
        c.select("soft")
        setpoint = 3e-9
        rec = c.probe.approach("approach-test", setpoint, "soft")
        # the tip started 1 um above the surface: contact needs ~1 um of stage travel
        gap = load_rig_file(RIG).overrides["sim_plant"]["surface_position_m"]
        assert gap == pytest.approx(1e-6)
        assert rec["contact_z_m"] == pytest.approx(gap, abs=20e-9), rec
        assert 0.0 <= rec["overshoot_fraction"] <= 0.2, rec
        assert rec["final_force_N"] >= setpoint
        z = c.probe.withdraw("approach-test")
        assert z == pytest.approx(rec["final_z_m"] - 2e-6, abs=1e-12)
    finally:
        graph.stop()


def test_a_killed_learner_leaves_the_tip_lifted(ros_context, executor, domain_id, fault_ledger):
    node = Node("test_probe_kill", context=ros_context)
    executor.add_node(node)
    seen = _positions(node)
    graph = _graph(domain_id, node)
    try:
        # An approach (the calibration before it is not what is tested: the withdraw after a
        # failure follows any session that approached) and a 1 s trajectory: the run the
        # learner dies in plays to its end before the withdraw, 1 s instead of 6 s.
        opts = SessionOptions(
            session_id="kill-lift",
            approach=True,
            max_iterations=6,
            spec=trajectory_spec(duration_s=1.0),
        )
        with fault_ledger.inject("kill", "miic_learner"):
            th, box = run_session_in_thread(graph, opts)
            deadline = time.monotonic() + 180
            while not box["reports"] and "error" not in box and time.monotonic() < deadline:
                time.sleep(0.05)
            assert box["reports"], f"learning never reported an iteration: {box.get('error')}"
            z_contact = seen[-1].point.z
            graph.kill("miic_learner")
            th.join(timeout=60)
            assert not th.is_alive() and "error" in box
            assert "miic_learner" in box["error"]
        assert graph.client.withdrawn, (
            [ln for ln in graph.lines if "withdraw" in ln or "after the failure" in ln],
            graph.log("probe_controller")[-1500:],
        )
        time.sleep(0.5)
        # lifted by the withdraw distance (2 um) from where the learning had the tip
        assert seen[-1].point.z == pytest.approx(z_contact - 2e-6, abs=1e-9)
    finally:
        graph.stop()


def test_an_approach_without_a_surface_in_travel_fails_the_session_step(inproc) -> None:
    """The session's side of a failed approach (nodes in this process, over DDS): the
    client raises SessionError with the controller's one line, and the stage is back where
    the approach started.  The procedure's own decision is tested below ROS
    (tests/core/test_approach.py::test_no_surface_within_the_travel_goes_back_and_fails)."""
    overrides = {
        name: dict(values)
        for name, values in load_rig_file(RIG).overrides.items()
        if name in ("sim_plant", "xy_stage", "deflection_sensor", "probe_controller")
    }
    # the surface 20 um away, the approach allowed 0.5 um of travel (10 steps of 50 nm: each
    # step is a stage move and a force read; 2 um took 40 of them for the same decision)
    overrides.setdefault("sim_plant", {})["surface_position_m"] = 20e-6
    overrides.setdefault("probe_controller", {}).update(
        approach_max_travel_m=0.5e-6, approach_max_step_m=50e-9
    )
    seen = _positions(inproc.client)
    inproc.start(
        "sim_plant", "xy_stage", "deflection_sensor", "probe_controller", overrides=overrides
    )
    c = SessionClient(inproc.client, inproc.check_alive, say=lambda _line: None)
    wait_until(
        lambda: all(ready() for ready in c.probe.pending().values()),
        60.0,
        "probe_controller's actions and the stage's services",
    )
    c.select("soft")
    with pytest.raises(SessionError) as err:
        c.probe.approach("nosurf", 3e-9)
    text = str(err.value)
    assert "no surface within 5e-07 m" in text and "went back" in text, text
    wait_until(lambda: seen and seen[-1].point.z == 0.0, 5.0, "the stage back at z = 0")
    assert seen[-1].point.z == pytest.approx(0.0, abs=1e-12)
