"""Driver lifecycle and the actions' cancel paths, against the real sim_plant over DDS."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from rclpy.node import Node

from nbvs_ros.launch import default_config_dir, node_argv
from nbvs_ros.msgconv import to_float_array
from nbvs_ros.session import SessionClient, SessionError, SessionOptions
from nbvs_ros.waiting import wait_until
from tests.helpers.services import lifecycle_transition

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def wait_future(fut, timeout=30.0):
    done = threading.Event()
    fut.add_done_callback(lambda _f: done.set())
    assert done.wait(timeout), "no answer"
    return fut.result()


@pytest.fixture
def rig(ros_context, executor, processes):
    for name in (
        "sim_plant",
        "xy_stage",
        "deflection_sensor",
        "z_piezo_driver",
        "trajectory_server",
        "miic_learner",
        "compliance_estimator",
    ):
        processes.start(name, node_argv(name, default_config_dir()))
    node = Node("action_probe", context=ros_context)
    executor.add_node(node)

    def alive() -> None:
        dead = processes.first_dead()
        if dead is not None:
            raise SessionError(f"{dead.name} died: {dead.lines[-5:]}")

    client = SessionClient(node, alive, say=lambda s: None)
    client.wait_ready()
    return node, client, processes


def waveform(volts: np.ndarray):
    from nbvs_msgs.msg import Waveform

    wf = Waveform(waveform_id="t", kind="miic_input", unit="V", sample_rate_hz=50e3)
    wf.samples = to_float_array(volts)
    return wf


def test_inactive_driver_refuses_goals(rig):
    from nbvs_msgs.action import ExecuteWaveform

    node, client, _ = rig
    goal = ExecuteWaveform.Goal(
        run_id="x", surface="soft", waveform=waveform(np.full(5000, 10.0)), preroll_s=0.0
    )
    gh = wait_future(client.exec_client.send_goal_async(goal))
    assert not gh.accepted  # unconfigured: output disabled


def test_limits_are_checked_before_playing(rig):
    from nbvs_msgs.action import ExecuteWaveform
    from nbvs_msgs.msg import SignalBlock

    from nbvs_ros.graph import COMMAND_QOS, Topics

    node, client, procs = rig
    played: list[str] = []
    node.create_subscription(
        SignalBlock, Topics.COMMAND, lambda m: played.append(m.run_id), COMMAND_QOS.profile()
    )
    client.activate("z_piezo_driver")
    client.activate("deflection_sensor")
    client.wait_streams()
    ok = ExecuteWaveform.Goal(
        run_id="fine", surface="soft", waveform=waveform(np.full(5000, 10.0)), preroll_s=0.0
    )
    res = wait_future(wait_future(client.exec_client.send_goal_async(ok)).get_result_async())
    assert res.result.success, res.result.message
    goal = ExecuteWaveform.Goal(
        run_id="too-high", surface="soft", waveform=waveform(np.full(5000, 400.0)), preroll_s=0.0
    )
    gh = wait_future(client.exec_client.send_goal_async(goal))
    res = wait_future(gh.get_result_async()).result
    assert not res.success and "v_max" in res.message and "400" in res.message
    time.sleep(0.5)
    assert "fine" in played  # the probe does see commands...
    assert "too-high" not in played  # ...and none of the refused run was played


def test_cancel_learning_ramps_down(rig):
    from nbvs_msgs.action import LearnTrajectory

    node, client, procs = rig
    client.activate("z_piezo_driver")
    client.activate("deflection_sensor")
    client.wait_streams()
    traj = client.generate(SessionOptions(session_id="c").spec)
    from nbvs_msgs.msg import SignalBlock

    from nbvs_ros.graph import COMMAND_QOS, Topics

    second = threading.Event()
    last_block: dict[str, float] = {}

    def on_command(m) -> None:
        last_block[m.run_id] = float(np.frombuffer(m.data)[-1])
        if m.run_id == "cancel-it02-soft" and m.block_index >= 5:
            second.set()

    node.create_subscription(SignalBlock, Topics.COMMAND, on_command, COMMAND_QOS.profile())
    goal = LearnTrajectory.Goal(
        session_id="cancel",
        trajectory_id=traj.waveform_id,
        surface="soft",
        max_iterations=6,
        target_e2_percent=0.0,
    )
    gh = wait_future(client.learn_client.send_goal_async(goal))
    assert gh.accepted
    assert second.wait(60.0), "the second iteration never started"
    wait_future(gh.cancel_goal_async())  # now inside the second run
    res = wait_future(gh.get_result_async(), 60.0)
    assert res.status == 5, res.result.message  # GoalStatus.STATUS_CANCELED
    # the driver's log reaches this process through its pipe's reader thread: wait for it
    drv = next(p for p in procs.children if p.name == "z_piezo_driver")
    stopped = "run cancel-it02-soft stopped at sample"
    wait_until(
        lambda: any(stopped in ln for ln in list(drv.lines)),
        30.0,
        lambda: f"the driver never logged {stopped!r}:\n" + "\n".join(list(drv.lines)[-20:]),
    )
    time.sleep(0.5)
    assert last_block["cancel-it02-soft"] == 0.0  # the cut-short run ended ramped to 0 V
    assert "cancel-it03-soft" not in last_block  # and learning did not go on


def test_deactivate_mid_run_ramps_down_paced(rig):
    """Deactivating the driver during a run stops it through the graceful branch: a paced
    ramp to 0 V within the slew limit, and the goal says why (not an emergency ramp)."""
    from lifecycle_msgs.msg import Transition
    from nbvs_msgs.action import ExecuteWaveform
    from nbvs_msgs.msg import SignalBlock

    from nbvs_ros.graph import BLOCK_QOS, COMMAND_QOS, Topics

    node, client, procs = rig
    blocks: list[np.ndarray] = []
    started = threading.Event()

    def on_command(m) -> None:
        if m.run_id == "long":
            blocks.append(np.frombuffer(m.data).copy())

    def on_photodiode(m) -> None:  # the plant answers: the run is really under way
        if m.run_id == "long" and m.block_index >= 3:
            started.set()

    node.create_subscription(SignalBlock, Topics.COMMAND, on_command, COMMAND_QOS.profile())
    node.create_subscription(SignalBlock, Topics.PHOTODIODE, on_photodiode, BLOCK_QOS.profile())
    client.activate("z_piezo_driver")
    client.activate("deflection_sensor")
    client.wait_streams()
    # 20 s at 30 V after a 0.1 s ramp: long enough to be cut mid-way.
    goal = ExecuteWaveform.Goal(
        run_id="long",
        surface="soft",
        waveform=waveform(np.full(1_000_000, 30.0)),
        preroll_s=0.0,
        ramp_s=0.1,
    )
    gh = wait_future(client.exec_client.send_goal_async(goal))
    assert gh.accepted
    assert started.wait(60.0), "the run never started"
    assert lifecycle_transition(node, "z_piezo_driver", Transition.TRANSITION_DEACTIVATE)
    res = wait_future(gh.get_result_async(), 60.0).result
    assert not res.success and "deactivated or shut down" in res.message, res.message
    time.sleep(0.5)
    u = np.concatenate(blocks)
    assert u[-1] == 0.0 and u.max() == 30.0
    assert np.abs(np.diff(u)).max() * 50e3 <= 5e6  # paced: within the slew limit throughout
    driver = "\n".join(next(p for p in procs.children if p.name == "z_piezo_driver").lines)
    assert "stopped at sample" in driver and "aborted at" not in driver, driver[-1500:]
