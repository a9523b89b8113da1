"""xy_stage over DDS: the sim stage moves the simulated plant (the closed-form rigid-surface
response proves it), the position is latched, the manual backend waits for the operator,
the daq backend's position / gain volts on ao1 of ``nbvs sim-daq`` (through the real nidaqmx
library) put the board's plant on the surface asked for, and bad
parameters are refused in one line."""

from __future__ import annotations

import subprocess
import threading
import time

import numpy as np
import pytest
from rclpy.node import Node

from nbvs_ros.launch import default_config_dir, node_argv, write_overrides
from nbvs_ros.procs import ros_env
from tests.backends.simdaq_proc import start_sim_daq

pytestmark = [pytest.mark.late_lane, pytest.mark.ros]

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
STAGE_GAIN = 2e-3  # m/V, the daq stage tests' stage gain (xy_stage and sim-daq alike)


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
    # Matched is not delivered: until the stage has the status, a move is tried (and fails
    # for want of a plant, 1 s); once it has it, moves are refused.
    deadline = time.monotonic() + 20.0
    resp = _select(node, "hard")
    while "a run is in progress" not in resp.message and time.monotonic() < deadline:
        assert "sim_plant did not follow" in resp.message, resp.message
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
def sim_daq(domain_id):
    """``nbvs sim-daq`` (noise-free plant; its stage input ao1 at the test's stage gain)."""
    dev = start_sim_daq(
        "--noise-v-rms", "0", "--stage-gain", str(STAGE_GAIN), "--hard-x-m", "4.9e-3",
        env=ros_env(domain_id),
    )  # fmt: skip
    try:
        yield dev
    finally:
        dev.stop()


def _play_on_the_piezo(address: str, u: np.ndarray) -> np.ndarray:
    """Play ``u`` (AO V) on Dev1/ao0 through the real nidaqmx library; ai0 on the same clock."""
    from nbvs_ros.backends.hardware.nidaqmx_io import DaqConfig, DaqTransport

    ai = DaqTransport(DaqConfig(grpc_address=address)).play_finite(u, "Dev1/ai0")
    assert ai is not None
    return ai


def test_daq_stage_moves_the_plant_of_the_simulated_board_through_nidaqmx(
    ros_context, executor, processes, sim_daq
) -> None:
    from nbvs_ros.core.physics.plant import PlantConfig, PlantSimulator

    _stage(
        processes, "backend:=daq", f"grpc_address:={sim_daq.address}",
        f"stage_gain_m_per_v:={STAGE_GAIN}", "x_channel:=Dev1/ao1", "settle_s:=0.0",
    )  # fmt: skip
    node = Node("stage_probe", context=ros_context)
    executor.add_node(node)
    # 0 -> 1 V -> 0 at AO (15 V at the piezo): the board's plant answers on ai0
    u = np.concatenate([np.linspace(0, 1, 2000), np.ones(3000), np.linspace(1, 0, 2000)])
    resp = _select(node, "hard")
    assert resp.success, resp.message
    on_hard = _play_on_the_piezo(sim_daq.address, u)
    resp = _select(node, "soft")
    assert resp.success, resp.message
    on_soft = _play_on_the_piezo(sim_daq.address, u)
    # one static write per move (V = x / gain: 5 mm / 2 mm/V = 2.5 V, then 0 V)
    assert sim_daq.rpcs("WriteAnalogF64") == 4  # two moves, two probes
    # Truth: a second plant in this process, on the surface the stage voltage selects
    # (x = 2.5 V * 2 mm/V = 5 mm >= the board's threshold 4.9 mm; 2.45 V would not be), fed the AO
    # delayed by the board latency (3 samples, 0 V held before) times the amplifier gain.
    delayed = 15.0 * np.concatenate([np.zeros(3), u])[: u.size]
    plant = PlantSimulator(PlantConfig(noise_V_rms=0.0), "soft")
    plant.select_surface("hard")
    np.testing.assert_allclose(on_hard, plant.process(delayed), rtol=0, atol=1e-12)
    plant.select_surface("soft")
    np.testing.assert_allclose(on_soft, plant.process(delayed), rtol=0, atol=1e-12)
    # the hard reference deflects by the whole travel: far more than the soft sample
    assert abs(on_hard[4000]) > 2 * abs(on_soft[4000])
    pos = _latched_position(node)
    assert pos is not None and pos.header.frame_id == "soft"


def test_daq_stage_fault_names_the_channel_and_code(
    ros_context, executor, processes, sim_daq
) -> None:
    _stage(processes, "backend:=daq", f"grpc_address:={sim_daq.address}", "x_channel:=Dev1/ao7")
    node = Node("stage_probe", context=ros_context)
    executor.add_node(node)
    resp = _select(node, "hard")
    assert not resp.success
    assert "Dev1/ao7" in resp.message and "-200170" in resp.message, resp.message
    assert "x_channel" in resp.message  # the fix
    assert processes.first_dead() is None
    assert sim_daq.rpcs("WriteAnalogF64") == 0


@pytest.mark.parametrize(
    ("params", "expect"),
    [
        (("backend:=robot",), "xy_stage.backend = 'robot'"),
        (("hard_x_m:=0.0",), "both at x=0"),
        (("backend:=daq", "stage_gain_m_per_v:=1e-6"), "needs 5000 V on Dev1/ao1"),
        (("backend:=daq", "ao_min_v:=5.0", "ao_max_v:=1.0"), "ao_min_v = 5 V is not below"),
        (("backend:=daq", "hard_y_m:=1e-3"), "y_channel is empty"),
        (("z_min_m:=1e-5", "z_max_m:=0.0"), "z_min_m = 1e-05 m is not below z_max_m = 0 m"),
        (("park_z_m:=0.005",), "park_z_m = 0.005 m is outside the z travel"),
        (
            ("backend:=daq", "z_channel:=Dev1/ao2", "z_gain_m_per_v:=1e-7"),
            "stage z = -0.0001 m needs -1000 V on Dev1/ao2",
        ),
    ],
)
def test_bad_parameters_are_refused_in_one_line(params, expect, domain_id) -> None:
    argv = node_argv("xy_stage", default_config_dir()) + [a for p in params for a in ("-p", p)]
    out = subprocess.run(argv, env=ros_env(domain_id), capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr[-1500:]
    errors = [ln for ln in out.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and expect in errors[0], out.stderr[-1500:]
    assert "Traceback" not in out.stderr
