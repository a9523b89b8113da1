"""xy_stage over DDS: the sim stage moves the simulated plant (the closed-form rigid-surface
response proves it), the position is latched, the manual backend waits for the operator,
the daq backend writes position / gain volts through the real nidaqmx library, and bad
parameters are refused in one line."""

from __future__ import annotations

import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from rclpy.node import Node

from nbvs_ros.launch import default_config_dir, node_argv, write_overrides
from nbvs_ros.procs import ros_env

pytestmark = [pytest.mark.ros]

RATE_HZ = 50e3  # sim_plant's default sample rate
G, C_T = 20e-9, 40e-9  # z gain (m/V), photodiode sensitivity (m/V)
#: A linear plant: identity hysteresis, one mode, no noise; the hard reference is rigid.
PLANT = {
    "z_dc_gain_m_per_v": G,
    "z_mode_frequency_hz": [3000.0],
    "z_mode_damping_ratio": [0.7],
    "z_mode_weight": [1.0],
    "hysteresis_thresholds_v": [0.0],
    "hysteresis_weights": [1.0],
    "sensitivity_m_per_v": C_T,
    "noise_v_rms": 0.0,
}
HARD_X_M = 5e-3  # config/xy_stage.yaml: hard_x_m (soft at 0, 0)
FAKE_DAQ = Path(__file__).resolve().parents[1] / "backends" / "_fake_daqmx_server.py"


def _wait(fut, timeout: float = 30.0):
    done = threading.Event()
    fut.add_done_callback(lambda _f: done.set())
    assert done.wait(timeout), "no answer"
    return fut.result()


def _until(pred, timeout: float = 30.0, poll: float = 0.05):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = pred()
        if value:
            return value
        time.sleep(poll)
    return pred()


def _stage(processes, *params: str):
    argv = node_argv("xy_stage", default_config_dir()) + [a for p in params for a in ("-p", p)]
    return processes.start("xy_stage", argv)


def _log(processes, name: str) -> str:
    return "\n".join(next(c for c in processes.children if c.name == name).lines)


def _select(node, surface: str, timeout: float = 60.0):
    from nbvs_msgs.srv import SelectSurface

    from nbvs_ros.graph import Topics

    cli = node.create_client(SelectSurface, Topics.SELECT_SURFACE)
    assert cli.wait_for_service(timeout_sec=60.0), "xy_stage did not come up"
    return _wait(cli.call_async(SelectSurface.Request(surface=surface)), timeout)


def _latched_position(node, timeout: float = 10.0):
    """A subscriber created now: the latched position (or None after ``timeout`` s)."""
    from geometry_msgs.msg import PointStamped

    from nbvs_ros.graph import LATCHED_QOS, Topics

    got: list = []
    node.create_subscription(PointStamped, Topics.STAGE_POSITION, got.append, LATCHED_QOS.profile())
    return _until(lambda: got[-1] if got else None, timeout)


def _hold_response(node, pub, got: list, run_id: str, u_hold: float) -> np.ndarray:
    """Play a ramp to ``u_hold`` V and a hold; the photodiode block (V) that came back."""
    from nbvs_ros.msgconv import make_block

    u = np.concatenate([np.linspace(0.0, u_hold, 2000), np.full(8000, u_hold)])
    n = len(got)
    pub.publish(
        make_block(
            run_id, "command", "V", u, first_sample_index=0, sample_rate_hz=RATE_HZ,
            block_index=0, last=True, surface="", stamp=node.get_clock().now().to_msg(),
        )
    )  # fmt: skip
    assert _until(lambda: len(got) > n), f"no photodiode block for {run_id}"
    return got[-1]


def test_sim_stage_moves_the_simulated_plant_and_latches_its_position(
    ros_context, executor, processes, tmp_path
) -> None:
    from nbvs_msgs.msg import SignalBlock

    from nbvs_ros.graph import BLOCK_QOS, COMMAND_QOS, Topics

    files = write_overrides({"sim_plant": PLANT}, tmp_path)
    processes.start("sim_plant", node_argv("sim_plant", default_config_dir(), files["sim_plant"]))
    _stage(processes, "settle_s:=0.0")
    node = Node("stage_probe", context=ros_context)
    executor.add_node(node)
    got: list = []
    node.create_subscription(SignalBlock, Topics.PHOTODIODE, got.append, BLOCK_QOS.profile())
    pub = node.create_publisher(SignalBlock, Topics.COMMAND, COMMAND_QOS.profile())

    resp = _select(node, "hard")
    assert resp.success and resp.surface == "hard", resp.message
    pos = _latched_position(node)  # a late subscriber still gets where the stage is
    assert pos is not None and pos.header.frame_id == "hard"
    assert (pos.point.x, pos.point.y) == (HARD_X_M, 0.0)
    assert _until(lambda: pub.get_subscription_count() > 0)

    u_hold = 2.0
    hard = _hold_response(node, pub, got, "stage-hard", u_hold)
    v = np.frombuffer(hard.data)
    # Rigid reference: the lever deflects by the whole piezo travel, d = G u, read as d / C_t.
    assert hard.surface == "hard"
    assert np.mean(v[-1000:]) == pytest.approx(G * u_hold / C_T, rel=1e-6)

    resp = _select(node, "soft")
    assert resp.success and resp.surface == "soft", resp.message
    soft = _hold_response(node, pub, got, "stage-soft", u_hold)
    assert soft.surface == "soft"
    # The soft sample takes part of the travel as indentation: the lever deflects less.
    assert np.mean(np.frombuffer(soft.data)[-1000:]) < 0.9 * G * u_hold / C_T
    plant_log = _log(processes, "sim_plant")
    assert f"stage at x={HARD_X_M:g}, y=0 m: tip on the hard surface" in plant_log, plant_log
    assert "stage at x=0, y=0 m: tip on the soft surface" in plant_log


def test_sim_stage_fails_clearly_without_a_plant(ros_context, executor, processes) -> None:
    _stage(processes, "move_timeout_s:=1.0", "settle_s:=0.0")
    node = Node("stage_probe", context=ros_context)
    executor.add_node(node)
    resp = _select(node, "hard")
    assert not resp.success
    assert "sim_plant did not follow the stage within 1 s" in resp.message, resp.message
    assert _select(node, "glass").message.startswith("unknown surface 'glass'")
    assert processes.first_dead() is None


def test_no_move_while_the_driver_executes_a_run(ros_context, executor, processes) -> None:
    """The driver's action status says a goal executes: the tip is in contact, no move."""
    from action_msgs.msg import GoalStatus, GoalStatusArray

    from nbvs_ros.graph import ACTION_STATUS_QOS, Topics

    _stage(processes, "move_timeout_s:=1.0", "settle_s:=0.0")
    node = Node("driver_status", context=ros_context)
    executor.add_node(node)
    pub = node.create_publisher(
        GoalStatusArray, f"{Topics.EXECUTE}/_action/status", ACTION_STATUS_QOS.profile()
    )

    def status(code: int) -> None:
        pub.publish(GoalStatusArray(status_list=[GoalStatus(status=code)]))

    status(GoalStatus.STATUS_EXECUTING)
    assert _until(lambda: pub.get_subscription_count() > 0)
    resp = _select(node, "hard")
    assert not resp.success and "a run is in progress" in resp.message, resp.message
    status(GoalStatus.STATUS_SUCCEEDED)
    resp = _select(node, "hard")  # allowed now (and fails only for want of a plant)
    assert "sim_plant did not follow" in resp.message, resp.message


def test_manual_stage_waits_for_the_operators_confirmation(
    ros_context, executor, processes
) -> None:
    from std_srvs.srv import Trigger

    from nbvs_ros.graph import Topics

    _stage(processes, "backend:=manual", "confirm_timeout_s:=2.0", "settle_s:=0.0")
    node = Node("operator", context=ros_context)
    executor.add_node(node)
    confirm = node.create_client(Trigger, Topics.STAGE_CONFIRM)
    assert confirm.wait_for_service(timeout_sec=60.0)

    # Nobody confirms: a clear failure after confirm_timeout_s, the node stays up.
    t0 = time.monotonic()
    resp = _select(node, "hard")
    took = time.monotonic() - t0
    assert not resp.success and 2.0 <= took < 10.0, (took, resp.message)
    assert f"no confirmation on {Topics.STAGE_CONFIRM} within 2 s" in resp.message
    assert processes.first_dead() is None
    assert _latched_position(node, 2.0) is None  # the stage was never said to be anywhere
    lonely = _wait(confirm.call_async(Trigger.Request()))
    assert not lonely.success and "no stage move is waiting" in lonely.message

    # The operator confirms in time: success, and the position is latched.
    from nbvs_msgs.srv import SelectSurface

    cli = node.create_client(SelectSurface, Topics.SELECT_SURFACE)
    fut = cli.call_async(SelectSurface.Request(surface="soft"))
    ok = _until(lambda: _wait(confirm.call_async(Trigger.Request())).success, 10.0, 0.2)
    assert ok, "the confirmation was never accepted"
    resp = _wait(fut)
    assert resp.success and resp.surface == "soft", resp.message
    pos = _latched_position(node)
    assert pos is not None and pos.header.frame_id == "soft" and pos.point.x == 0.0
    log = _log(processes, "xy_stage")
    line = "move the stage to the soft surface (x=0, y=0 m) and call /nbvs/xy_stage/confirm"
    assert line in log, log[-1500:]


@pytest.fixture
def fake_daq(tmp_path):
    """The fake NI-DAQmx gRPC server (temporary stand-in of nbvs sim-daq): (address, log)."""
    log = tmp_path / "rpc.log"
    proc = subprocess.Popen(
        [sys.executable, str(FAKE_DAQ), "--port", "0", "--log", str(log)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline() if proc.stdout else ""
        m = re.search(r"listening on (127\.0\.0\.1:\d+)", line)
        assert m, f"fake DAQ server did not start: {line!r}"
        yield m.group(1), log
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def _writes(log: Path) -> list[tuple[str, float]]:
    """(task, value) of every WriteAnalogF64 the fake received, after the channel it made."""
    text = log.read_text()
    chans = dict(
        re.findall(
            r'CreateAOVoltageChan task \{ name: "([^"]+)" \} physical_channel: "([^"]+)"', text
        )
    )
    writes = re.findall(r'WriteAnalogF64 task \{ name: "([^"]+)" \}.*write_array: (\S+)', text)
    return [(chans[t], float(v)) for t, v in writes]


def test_daq_stage_writes_position_over_gain_volts_through_nidaqmx(
    ros_context, executor, processes, fake_daq
) -> None:
    addr, log = fake_daq
    gain = 2e-3  # m/V
    _stage(
        processes, "backend:=daq", f"grpc_address:={addr}", f"stage_gain_m_per_v:={gain}",
        "x_channel:=Dev1/ao1", "settle_s:=0.0",
    )  # fmt: skip
    node = Node("stage_probe", context=ros_context)
    executor.add_node(node)
    resp = _select(node, "hard")
    assert resp.success, resp.message
    resp = _select(node, "soft")
    assert resp.success, resp.message
    # V = x / gain: 5 mm / 2 mm/V = 2.5 V for the hard reference, 0 V for the sample.
    assert _writes(log) == [("Dev1/ao1", HARD_X_M / gain), ("Dev1/ao1", 0.0)]
    pos = _latched_position(node)
    assert pos is not None and pos.header.frame_id == "soft"


def test_daq_stage_fault_names_the_channel_and_code(
    ros_context, executor, processes, fake_daq
) -> None:
    addr, log = fake_daq
    _stage(processes, "backend:=daq", f"grpc_address:={addr}", "x_channel:=Dev1/ao7")
    node = Node("stage_probe", context=ros_context)
    executor.add_node(node)
    resp = _select(node, "hard")
    assert not resp.success
    assert "Dev1/ao7" in resp.message and "-200170" in resp.message, resp.message
    assert "x_channel" in resp.message  # the fix
    assert processes.first_dead() is None
    assert _writes(log) == []


@pytest.mark.parametrize(
    ("params", "expect"),
    [
        (("backend:=robot",), "xy_stage.backend = 'robot'"),
        (("hard_x_m:=0.0",), "both at x=0"),
        (("backend:=daq", "stage_gain_m_per_v:=1e-6"), "needs 5000 V on Dev1/ao1"),
        (("backend:=daq", "ao_min_v:=5.0", "ao_max_v:=1.0"), "ao_min_v = 5 V is not below"),
        (("backend:=daq", "hard_y_m:=1e-3"), "y_channel is empty"),
    ],
)
def test_bad_parameters_are_refused_in_one_line(params, expect, domain_id) -> None:
    argv = node_argv("xy_stage", default_config_dir()) + [a for p in params for a in ("-p", p)]
    out = subprocess.run(argv, env=ros_env(domain_id), capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr[-1500:]
    errors = [ln for ln in out.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and expect in errors[0], out.stderr[-1500:]
    assert "Traceback" not in out.stderr
