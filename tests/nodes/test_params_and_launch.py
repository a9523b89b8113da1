"""Parameters from config/*.yaml, refused values, the launcher's start/stop and reaping."""

from __future__ import annotations

import importlib
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from nbvs_ros.graph import LAUNCHED_NODES
from nbvs_ros.launch import default_config_dir, node_argv
from nbvs_ros.nodes.params import params_yaml
from nbvs_ros.procs import ros_env, with_default_sigint
from tests.nodes.graph_helpers import pid_alive

pytestmark = pytest.mark.ros


@pytest.mark.parametrize("name", LAUNCHED_NODES)
def test_config_files_match_the_parameter_tables(name):
    mod = importlib.import_module(f"nbvs_ros.nodes.{name}")
    path = default_config_dir() / f"{name}.yaml"
    assert path.read_text() == params_yaml(name, mod.PARAMS), (
        f"{path} is stale: run scripts/gen_config.py"
    )


def run_node(name: str, domain_id: int, *ros_args: str, timeout: float = 60.0):
    argv = node_argv(name, default_config_dir()) + list(ros_args)
    return subprocess.run(
        argv, env=ros_env(domain_id), capture_output=True, text=True, timeout=timeout
    )


def test_out_of_range_parameter_is_refused_at_start(domain_id):
    out = run_node("sim_plant", domain_id, "-p", "oversampling:=0")
    assert out.returncode == 2
    line = [ln for ln in out.stderr.splitlines() if ln.startswith("error:")]
    assert line, out.stderr
    assert "sim_plant.oversampling" in line[0] and "0" in line[0] and "[1, 1024]" in line[0]
    assert "Traceback" not in out.stderr


def test_wrong_choice_is_refused_at_start(domain_id):
    out = run_node("z_piezo_driver", domain_id, "-p", "backend:=nidaq")
    assert out.returncode == 2
    assert "z_piezo_driver.backend = 'nidaq'" in out.stderr and "'sim'" in out.stderr


def test_params_file_is_used(domain_id, tmp_path):
    bad = tmp_path / "sim_plant.yaml"
    bad.write_text("sim_plant:\n  ros__parameters:\n    noise_v_rms: 5.0\n")
    argv = [node_argv("sim_plant", tmp_path)[0], "--ros-args", "--params-file", str(bad)]
    out = subprocess.run(argv, env=ros_env(domain_id), capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "sim_plant.noise_v_rms = 5.0" in out.stderr


def test_invalid_runtime_set_is_refused(ros_context, executor, processes):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from rclpy.node import Node

    # tip_radius_m may change at run time (deflection_sensor's calibration is read-only now).
    processes.start("compliance_estimator", node_argv("compliance_estimator", default_config_dir()))
    node = Node("param_probe", context=ros_context)
    executor.add_node(node)
    cli = node.create_client(SetParameters, "/compliance_estimator/set_parameters")
    assert cli.wait_for_service(timeout_sec=30)
    p = Parameter(
        name="tip_radius_m",
        value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=-1.0),
    )
    resp = cli.call(SetParameters.Request(parameters=[p]), timeout_sec=10)
    assert resp is not None and not resp.results[0].successful
    reason = resp.results[0].reason
    assert "tip_radius_m" in reason and "-1.0" in reason, reason


def children_of(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True)
    return [int(x) for x in out.stdout.split()]


def launch(domain_id: int) -> subprocess.Popen:
    return subprocess.Popen(  # SIGINT at its default, as in a foreground terminal
        with_default_sigint(
            [
                str(Path(sys.executable).parent / "nbvs"),
                "launch",
                "--sim",
                "--domain-id",
                str(domain_id),
            ]
        ),
        env=ros_env(domain_id),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
        cwd=tempfile.mkdtemp(prefix="nbvs-launch-"),
    )


def wait_children(proc: subprocess.Popen, n: int, timeout: float = 60.0) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        kids = children_of(proc.pid)
        if len(kids) >= n:
            return kids
        time.sleep(0.2)
    raise AssertionError(f"launcher started {children_of(proc.pid)} of {n} nodes")


@pytest.mark.slow
def test_launch_stops_all_on_ctrl_c(domain_id):
    proc = launch(domain_id)
    try:
        kids = wait_children(proc, len(LAUNCHED_NODES))
        time.sleep(3.0)  # let the nodes come up
        os.kill(proc.pid, signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, out
    assert "interrupted" in out
    assert not [k for k in kids if pid_alive(k)]
    assert "[sim_plant]" in out and "[miic_learner]" in out  # prefixed logs


@pytest.mark.slow
def test_launch_stops_all_when_one_dies(domain_id):
    proc = launch(domain_id)
    try:
        kids = wait_children(proc, len(LAUNCHED_NODES))
        time.sleep(3.0)
        os.kill(kids[-1], signal.SIGKILL)
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 1
    assert re.search(r"node \w+ exited with status -9", out), out[-2000:]
    assert not [k for k in kids if pid_alive(k)]


@pytest.mark.slow
def test_measure_runs_a_session_on_an_already_running_graph(domain_id, tmp_path):
    import json

    proc = launch(domain_id)
    try:
        wait_children(proc, len(LAUNCHED_NODES))
        out = subprocess.run(
            [
                str(Path(sys.executable).parent / "nbvs"),
                "measure",
                "--json",
                str(tmp_path / "m.json"),
                "--no-report",
                "--session-id",
                "measured",
            ],
            env=ros_env(domain_id),
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
        result = json.loads((tmp_path / "m.json").read_text())
        assert min(r["e2_percent"] for r in result["miic"]["iterations"]) <= 1.0
        assert Path(result["bag"]).name == "measured" and result["bag_messages"] > 1000
        # The graph is still up after the session: a second session works too.
        again = subprocess.run(
            [
                str(Path(sys.executable).parent / "nbvs"),
                "measure",
                "--no-report",
                "--session-id",
                "measured-2",
                "--iterations",
                "2",
            ],
            env=ros_env(domain_id),
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert again.returncode == 0, again.stderr[-2000:]
    finally:
        os.kill(proc.pid, signal.SIGINT)
        proc.communicate(timeout=60)
    assert proc.returncode == 0


def test_override_file_wins_over_the_config_file(domain_id, tmp_path):
    """A second params file (launch overrides) replaces the first file's value: an override
    noise of 5 V (out of range) is what the node sees, and refuses."""
    from nbvs_ros.launch import write_overrides

    files = write_overrides({"sim_plant": {"noise_v_rms": 5.0}}, tmp_path / "ov")
    assert files["sim_plant"].name == "sim_plant.override.yaml"
    argv = node_argv("sim_plant", default_config_dir(), files["sim_plant"])
    out = subprocess.run(argv, env=ros_env(domain_id), capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "sim_plant.noise_v_rms = 5.0" in out.stderr, out.stderr


def test_overrides_for_a_node_not_started_are_refused(domain_id):
    from nbvs_ros.launch import start_graph

    with pytest.raises(ValueError, match="sim_plant, which this graph does not start"):
        start_graph(domain_id, sim=False, overrides={"sim_plant": {"seed": 1}})
