"""Parameters from config/*.yaml, refused values, the launcher's start/stop and reaping."""

from __future__ import annotations

import importlib
import json
import subprocess
from pathlib import Path

import pytest

from nbvs_ros.graph import LAUNCHED_NODES
from nbvs_ros.launch import default_config_dir, node_argv
from nbvs_ros.nodes.params import params_yaml
from nbvs_ros.procs import ros_env
from tests.helpers.launched import NBVS, Launched
from tests.helpers.services import call_answered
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
    p = Parameter(
        name="tip_radius_m",
        value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=-1.0),
    )
    resp = call_answered(cli, SetParameters.Request(parameters=[p]), "set tip_radius_m")
    assert not resp.results[0].successful
    reason = resp.results[0].reason
    assert "tip_radius_m" in reason and "-1.0" in reason, reason


@pytest.mark.slow
def test_measure_runs_sessions_on_a_running_graph_and_ctrl_c_stops_it(domain_id, tmp_path):
    """``nbvs launch --sim``, two ``nbvs measure`` sessions on it (the graph stays up after
    the first), then Ctrl-C: the launcher stops every node and exits 0.  The first session
    is the paper's (6 s: its tracking is asserted), the second a short one (1 s)."""
    launch = Launched(domain_id, tmp_path)
    try:
        pids = launch.node_pids()
        out = _measure(
            domain_id,
            tmp_path,
            *("--json", str(tmp_path / "m.json"), "--session-id", "measured"),
        )
        assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
        result = json.loads((tmp_path / "m.json").read_text())
        assert min(r["e2_percent"] for r in result["miic"]["iterations"]) <= 1.0
        assert Path(result["bag"]).name == "measured" and result["bag_messages"] > 1000
        # The graph is still up after the session: a second session works too.
        again = _measure(
            domain_id,
            tmp_path,
            "--duration",
            "1",
            "--session-id",
            "measured-2",
            "--iterations",
            "2",
        )
        assert again.returncode == 0, again.stderr[-2000:]
        launch.interrupt()
        rc = launch.wait(60)
    finally:
        launch.close()
    text = launch.output()
    assert rc == 0, text[-3000:]
    assert "interrupted" in text
    assert not [pid for pid in pids.values() if pid_alive(pid)], launch.stopped_codes()
    assert "[sim_plant]" in text and "[miic_learner]" in text  # prefixed logs


def _measure(domain_id: int, cwd: Path, *flags: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [NBVS, "measure", "--no-report", *flags],
        env=ros_env(domain_id),
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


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
