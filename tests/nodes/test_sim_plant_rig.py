"""sim_plant built from a rig description, over DDS: the static deflection on a finite hard
reference and the z DC gain show in the photodiode output as the closed form says."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from rclpy.node import Node

from nbvs_ros.io.rig_file import parse_rig
from nbvs_ros.launch import default_config_dir, node_argv, write_overrides

pytestmark = [pytest.mark.ros]

RATE_HZ = 50e3  # sim_plant's default sample rate (config/sim_plant.yaml)
G, K, C_T, K_H = 20e-9, 0.5, 40e-9, 0.3  # m/V, N/m, m/V, N/m

RIG = {
    "z_dynamics": {
        "dc_gain_m_per_V": G,
        "modes": [{"frequency_Hz": 3000.0, "damping_ratio": 0.7, "weight": 1.0}],
    },
    "hysteresis": {"thresholds_V": [0.0], "weights": [1.0]},  # identity
    "hard_reference": {"stiffness_N_per_m": K_H},
    "cantilever": {"spring_constant_N_per_m": K, "sensitivity_m_per_V": C_T},
    "noise": {"photodiode_V_rms": 0.0},
}


def _start_plant(processes, tmp_path, rig: dict):
    files = write_overrides(parse_rig(rig, "test").overrides, tmp_path)
    processes.start("sim_plant", node_argv("sim_plant", default_config_dir(), files["sim_plant"]))


def test_sim_plant_plays_the_rig_files_dc_gain_and_hard_reference(
    ros_context, executor, processes, tmp_path
) -> None:
    from geometry_msgs.msg import PointStamped
    from nbvs_msgs.msg import SignalBlock
    from std_msgs.msg import String

    from nbvs_ros.graph import BLOCK_QOS, COMMAND_QOS, LATCHED_QOS, Topics
    from nbvs_ros.msgconv import make_block

    _start_plant(processes, tmp_path, RIG)
    node = Node("rig_probe", context=ros_context)
    executor.add_node(node)
    got: list = []
    node.create_subscription(SignalBlock, Topics.PHOTODIODE, got.append, BLOCK_QOS.profile())
    pub = node.create_publisher(SignalBlock, Topics.COMMAND, COMMAND_QOS.profile())
    # The test is the stage: the plant follows its latched position (x past the plant's
    # hard_reference_x_m, 2.5 mm by default, puts the hard reference under the tip).
    answers: list = []
    node.create_subscription(
        String, Topics.SIM_PLANT_SURFACE, answers.append, LATCHED_QOS.profile()
    )
    stage = node.create_publisher(PointStamped, Topics.STAGE_POSITION, LATCHED_QOS.profile())
    at = PointStamped()
    at.header.frame_id = "somewhere"  # the plant must not read the label
    at.point.x = 5e-3
    stage.publish(at)
    deadline = time.monotonic() + 60.0
    while not answers and time.monotonic() < deadline:
        time.sleep(0.05)
    assert answers, "sim_plant did not follow the stage"
    assert json.loads(answers[-1].data)["surface"] == "hard"
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)

    u_hold = 2.0
    u = np.concatenate([np.linspace(0.0, u_hold, 2000), np.full(8000, u_hold)])
    pub.publish(
        make_block(
            "rig-kh", "command", "V", u, first_sample_index=0, sample_rate_hz=RATE_HZ,
            block_index=0, last=True, surface="hard", stamp=node.get_clock().now().to_msg(),
        )
    )  # fmt: skip
    deadline = time.monotonic() + 30.0
    while not got and time.monotonic() < deadline:
        time.sleep(0.05)
    assert got, "no photodiode block came back"
    v = np.frombuffer(got[0].data)
    assert v.size == u.size and got[0].surface == "hard"
    # Lever and reference in series: d = k_h / (K + k_h) * G u, read as V = d / C_t.
    expect = K_H / (K + K_H) * G * u_hold / C_T
    assert np.mean(v[-1000:]) == pytest.approx(expect, rel=1e-6)
    assert abs(expect - G * u_hold / C_T) > 0.5  # the rigid reference would read 1 V
    log = "\n".join(next(c for c in processes.children if c.name == "sim_plant").lines)
    assert "z 20 nm/V with 1 modes" in log and "hard reference 0.3 N/m" in log, log[-800:]


def test_sim_plant_refuses_mode_lists_of_unequal_length_in_one_line(processes, tmp_path):
    files = write_overrides(
        {"sim_plant": {"z_mode_weight": [1.0], "z_mode_frequency_hz": [1000.0, 2000.0]}},
        tmp_path,
    )
    proc = processes.start(
        "sim_plant", node_argv("sim_plant", default_config_dir(), files["sim_plant"])
    )
    deadline = time.monotonic() + 60.0
    while processes.first_dead() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    dead = processes.first_dead()
    assert dead is not None and dead.returncode == 2, proc
    errors = [line for line in dead.lines if "error:" in line]
    assert len(errors) == 1 and "Traceback" not in "\n".join(dead.lines), dead.lines
    assert "z_mode_frequency_hz has 2" in errors[0] and "z_mode_weight has 1" in errors[0]
