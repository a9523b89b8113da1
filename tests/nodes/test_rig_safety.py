"""What the piezo really sees: the driver's slew checks and the plant's rate check, over DDS.

A real z_piezo_driver and sim_plant (separate processes, the test's own domain); the probe
subscribes to ``/nbvs/piezo/command`` and ``/nbvs/raw/photodiode`` and judges the played
samples itself (independent of the driver's own checks).
"""

from __future__ import annotations

import threading
import time
from collections import defaultdict

import numpy as np
import pytest
from rclpy.node import Node

from nbvs_ros.launch import default_config_dir, node_argv
from nbvs_ros.msgconv import to_float_array
from nbvs_ros.session import SessionClient, SessionError
from tests.helpers.services import call_answered

pytestmark = [pytest.mark.late_lane, pytest.mark.ros, pytest.mark.slow, pytest.mark.fault]

RATE_HZ = 50e3  # the driver's rate (config/z_piezo_driver.yaml)
SLEW_LIMIT_V_PER_S = 5.0e6  # the driver's max_slew_v_per_s (config/z_piezo_driver.yaml)


def wait_future(fut, timeout: float = 30.0):
    done = threading.Event()
    fut.add_done_callback(lambda _f: done.set())
    assert done.wait(timeout), "no answer"
    return fut.result()


class Probe:
    """Every command and photodiode block, by run id, in arrival order."""

    def __init__(self, node: Node) -> None:
        from nbvs_msgs.msg import SignalBlock

        from nbvs_ros.graph import BLOCK_QOS, COMMAND_QOS, Topics

        self.lock = threading.Lock()
        self.command: dict[str, list] = defaultdict(list)
        self.photodiode: dict[str, list] = defaultdict(list)
        node.create_subscription(
            SignalBlock, Topics.COMMAND, lambda m: self._add(self.command, m), COMMAND_QOS.profile()
        )
        node.create_subscription(
            SignalBlock,
            Topics.PHOTODIODE,
            lambda m: self._add(self.photodiode, m),
            BLOCK_QOS.profile(),
        )

    def _add(self, table: dict, msg) -> None:
        with self.lock:
            table[msg.run_id].append(
                (int(msg.first_sample_index), np.frombuffer(msg.data).copy(), msg.sample_rate_hz)
            )

    def max_slew_V_per_s(self, run_id: str) -> float:
        """Largest |step| * rate of the run's commands, the first one from 0 V (idle output)."""
        with self.lock:
            blocks = sorted(self.command[run_id], key=lambda b: b[0])
        if not blocks:
            return 0.0
        u = np.concatenate([b[1] for b in blocks])
        assert sum(b[1].size for b in blocks) == blocks[-1][0] + blocks[-1][1].size
        return float(np.max(np.abs(np.diff(np.concatenate(([0.0], u)))))) * blocks[0][2]


def start_rig(ros_context, executor, processes, plant_args: tuple[str, ...] = ()):
    cfg = default_config_dir()
    processes.start("sim_plant", node_argv("sim_plant", cfg) + list(plant_args))
    processes.start("z_piezo_driver", node_argv("z_piezo_driver", cfg))
    node = Node("safety_probe", context=ros_context)
    executor.add_node(node)
    probe = Probe(node)

    def alive() -> None:
        dead = processes.first_dead()
        if dead is not None:
            raise SessionError(f"{dead.name} died: {dead.lines[-5:]}")

    client = SessionClient(node, alive, say=lambda s: None)
    assert client.exec_client.wait_for_server(timeout_sec=60.0)
    client.activate("z_piezo_driver")
    # The driver's backend is matched with the plant once both block topics are linked.
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        pubs = {i.node_name for i in node.get_publishers_info_by_topic("/nbvs/piezo/command")}
        subs = {i.node_name for i in node.get_subscriptions_info_by_topic("/nbvs/piezo/command")}
        if "z_piezo_driver" in pubs and "sim_plant" in subs:
            break
        time.sleep(0.1)
    time.sleep(0.5)
    return client, probe


def constant_goal(run_id: str, volts: float, ramp_s: float, n: int = 5000):
    from nbvs_msgs.action import ExecuteWaveform
    from nbvs_msgs.msg import Waveform

    wf = Waveform(waveform_id=run_id, kind="miic_input", unit="V", sample_rate_hz=RATE_HZ)
    wf.samples = to_float_array(np.full(n, volts))
    return ExecuteWaveform.Goal(
        run_id=run_id, surface="soft", waveform=wf, preroll_s=0.0, ramp_s=ramp_s
    )


def execute(client, goal, timeout: float = 60.0):
    gh = wait_future(client.exec_client.send_goal_async(goal))
    assert gh.accepted
    return wait_future(gh.get_result_async(), timeout).result


@pytest.fixture
def rig(ros_context, executor, processes):
    return start_rig(ros_context, executor, processes)


def test_step_from_the_present_output_is_slew_checked(rig):
    client, probe = rig
    # With a 0.1 s ramp the same 150 V level is fine (steepest ramp step ~2.4e5 V/s)...
    ok = execute(client, constant_goal("ramped", 150.0, ramp_s=0.1))
    assert ok.success, ok.message
    # ...but without a ramp the first sample jumps 0 -> 150 V: 7.5e6 V/s > 5e6 V/s.
    res = execute(client, constant_goal("step", 150.0, ramp_s=0.0))
    assert not res.success, res.message
    assert "max_slew_v_per_s" in res.message and "ramp_s" in res.message, res.message
    time.sleep(1.0)
    assert probe.command["ramped"], "the probe saw no commands at all"
    assert probe.max_slew_V_per_s("ramped") <= SLEW_LIMIT_V_PER_S
    assert probe.max_slew_V_per_s("step") <= SLEW_LIMIT_V_PER_S  # nothing of it was played
    assert not probe.command["step"]


def test_plant_refuses_a_run_at_another_sample_rate(ros_context, executor, processes):
    # The plant simulates at 25 kHz, the driver plays at 50 kHz: simulating the blocks would
    # halve every time constant.  The run must fail naming both rates, with nothing measured.
    client, probe = start_rig(ros_context, executor, processes, ("-p", "sample_rate_hz:=25000.0"))
    t0 = time.monotonic()
    res = execute(client, constant_goal("mismatch", 10.0, ramp_s=0.1, n=50_000))
    took_s = time.monotonic() - t0
    assert not res.success, res.message
    assert "50000 Hz" in res.message and "25000 Hz" in res.message, res.message
    assert "sample_rate_hz" in res.message, res.message
    assert took_s < 4.0, f"failed only after {took_s:.1f} s (the ack timeout, not the cause)"
    time.sleep(1.0)
    assert probe.command["mismatch"], "the probe saw no commands at all"
    assert not probe.photodiode["mismatch"]  # no photodiode block of the refused run
    plant = "\n".join(next(c for c in processes.children if c.name == "sim_plant").lines)
    assert "25000 Hz" in plant and "50000 Hz" in plant, plant[-1500:]


def test_cancel_ramp_too_steep_for_the_slew_limit_is_refused(rig):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    client, probe = rig
    # A 1-sample ramp down from 150 V would slew at 7.5e6 V/s when the run ends or is cut.
    cli = client.node.create_client(SetParameters, "/z_piezo_driver/set_parameters")
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=0.0)
    resp = call_answered(
        cli,
        SetParameters.Request(parameters=[Parameter(name="ramp_down_s", value=value)]),
        "set ramp_down_s",
    )
    assert resp.results[0].successful, resp.results[0].reason
    res = execute(client, constant_goal("abrupt-end", 150.0, ramp_s=0.1))
    assert not res.success, res.message
    assert "max_slew_v_per_s" in res.message and "ramp_down_s" in res.message, res.message
    time.sleep(1.0)
    assert probe.max_slew_V_per_s("abrupt-end") <= SLEW_LIMIT_V_PER_S


def test_goal_longer_than_max_run_s_is_refused_before_allocating(rig):
    # ramp_s = 1e4 s would compose a 5e8-sample (4 GB) run and play it for hours.
    client, probe = rig
    t0 = time.monotonic()
    res = execute(client, constant_goal("endless", 1.0, ramp_s=1.0e4))
    assert not res.success and "max_run_s" in res.message, res.message
    assert time.monotonic() - t0 < 10.0
    for bad in (float("nan"), -1.0):
        res = execute(client, constant_goal(f"bad{bad!s}".replace(".", ""), 1.0, ramp_s=bad))
        assert not res.success and "ramp_s" in res.message, res.message
    time.sleep(0.5)
    assert not probe.command["endless"]
    ok = execute(client, constant_goal("after", 1.0, ramp_s=0.1))  # the driver still serves
    assert ok.success, ok.message
