"""Parameters that would silently not apply: unknown keys, missing params files, runtime sets."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
from nbvs_msgs.srv import GenerateTrajectory

from nbvs_ros.graph import LAUNCHED_NODES, Topics
from nbvs_ros.launch import default_config_dir, node_executable
from nbvs_ros.procs import ros_env
from tests.helpers.services import call_answered

pytestmark = [pytest.mark.late_lane, pytest.mark.ros, pytest.mark.fault]


def start_with_params(name: str, params: Path, domain_id: int, timeout_s: float = 30.0):
    argv = [node_executable(name), "--ros-args", "--params-file", str(params)]
    return subprocess.run(
        argv, env=ros_env(domain_id), capture_output=True, text=True, timeout=timeout_s
    )


@pytest.mark.parametrize("key", ["vmax", "v_maxx"])
def test_misspelt_parameter_in_params_file_is_refused_at_start(key, domain_id, tmp_path):
    params = tmp_path / "z_piezo_driver.yaml"
    params.write_text(
        f"z_piezo_driver:\n  ros__parameters:\n    {key}: 100.0\n    use_sim_time: false\n"
    )
    out = start_with_params("z_piezo_driver", params, domain_id)
    assert out.returncode == 2, out.stdout[-1500:] + out.stderr[-1500:]
    errors = [ln for ln in out.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, out.stderr
    line = errors[0]
    assert f"z_piezo_driver has no parameter {key} " in line, line
    assert str(params) in line, line  # the file it came from
    assert "v_max" in line and "max_slew_v_per_s" in line, line  # the allowed names
    assert "use_sim_time" not in line  # ROS's own parameters stay allowed
    assert "Traceback" not in out.stderr


def test_known_parameters_and_ros_internal_ones_start(domain_id, tmp_path, probe):
    # The shipped file plus use_sim_time: the node comes up - it serves its service, which
    # it creates after every parameter was checked - and keeps running.
    params = tmp_path / "trajectory_server.yaml"
    text = (default_config_dir() / "trajectory_server.yaml").read_text()
    params.write_text(text + "    use_sim_time: false\n")
    argv = [node_executable("trajectory_server"), "--ros-args", "--params-file", str(params)]
    proc = subprocess.Popen(argv, env=ros_env(domain_id), stderr=subprocess.PIPE, text=True)
    try:
        gen = probe.create_client(GenerateTrajectory, Topics.GENERATE_TRAJECTORY)
        deadline = time.monotonic() + 60.0
        while not gen.service_is_ready() and proc.poll() is None:
            assert time.monotonic() < deadline, "trajectory_server never served its service"
            time.sleep(0.1)
        time.sleep(0.5)
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def processes_mentioning(text: str) -> list[str]:
    found = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            args = cmdline.read_bytes().split(b"\0")
        except OSError:
            continue
        if any(text.encode() in a for a in args):
            found.append(b" ".join(args).decode(errors="replace"))
    return found


@pytest.mark.parametrize("missing", ["sim_plant", "z_piezo_driver"])
def test_launch_refuses_a_config_dir_with_a_missing_file(missing, domain_id, tmp_path):
    cdir = tmp_path / "my-config"
    cdir.mkdir()
    for name in LAUNCHED_NODES:
        if name != missing:
            (cdir / f"{name}.yaml").write_text((default_config_dir() / f"{name}.yaml").read_text())
    nbvs = str(Path(sys.executable).parent / "nbvs")
    out = subprocess.run(
        [nbvs, "launch", "--sim", "--config-dir", str(cdir), "--domain-id", str(domain_id)],
        capture_output=True,
        text=True,
        timeout=30,
        cwd=tmp_path,
    )
    assert out.returncode == 2, out.stdout[-1500:] + out.stderr[-1500:]
    errors = [ln for ln in out.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and str(cdir / f"{missing}.yaml") in errors[0], out.stderr
    assert "Traceback" not in out.stderr
    assert not processes_mentioning(str(cdir)), "a node was started from the refused config dir"


# -- runtime changes: applied, or refused as read-only ------------------------------------


def set_param(node, executor_node_name: str, name: str, value):
    """SetParameters on ``/<node>/set_parameters``; the SetParametersResult."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    cli = node.create_client(SetParameters, f"/{executor_node_name}/set_parameters")
    req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    resp = call_answered(cli, req, f"{executor_node_name} set_parameters")  # same answer twice
    node.destroy_client(cli)
    return resp.results[0]


@pytest.fixture
def probe(ros_context, executor):
    from rclpy.node import Node

    node = Node("param_probe", context=ros_context)
    executor.add_node(node)
    return node


def publish_run(node, topic: str, run_id: str, signal: str, unit: str, data, fs: float) -> None:
    from nbvs_msgs.msg import SignalBlock

    from nbvs_ros.graph import BLOCK_QOS
    from nbvs_ros.msgconv import make_block
    from nbvs_ros.stream import split_blocks

    pub = node.create_publisher(SignalBlock, topic, BLOCK_QOS.profile())
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    blocks = split_blocks(data.size, 5000)
    for k, (a, b) in enumerate(blocks):
        pub.publish(
            make_block(
                run_id,
                signal,
                unit,
                data[a:b],
                first_sample_index=a,
                sample_rate_hz=fs,
                block_index=k,
                last=k == len(blocks) - 1,
                record_start_index=0,
                record_length=data.size,
                surface="soft" if run_id == "soft" else "hard",
                stamp=node.get_clock().now().to_msg(),
            )
        )


@pytest.mark.slow
def test_runtime_tip_radius_applies_to_the_next_estimate(processes, probe):
    import numpy as np
    from nbvs_msgs.srv import EstimateCompliance

    from nbvs_ros.core.model.rig import TABLE_II_AVERAGE, Tip
    from nbvs_ros.core.physics.synthetic import synthetic_record
    from nbvs_ros.graph import Topics
    from nbvs_ros.launch import node_argv

    processes.start("compliance_estimator", node_argv("compliance_estimator", default_config_dir()))
    # Exact records of the Table II sample indented by a tip 4x the configured radius.
    fs = 50e3
    radius_m = 4.0 * Tip().radius_m
    p_N, h_m = synthetic_record(fs=fs, duration_s=2.0, tip=Tip(radius_m=radius_m))
    publish_run(probe, Topics.FORCE, "soft", "force", "N", p_N, fs)
    publish_run(probe, Topics.DEFLECTION, "soft", "deflection", "m", np.zeros_like(h_m), fs)
    publish_run(probe, Topics.DEFLECTION, "hard", "deflection", "m", h_m, fs)
    cli = probe.create_client(EstimateCompliance, Topics.ESTIMATE)
    assert cli.wait_for_service(timeout_sec=30.0)

    def estimate():
        req = EstimateCompliance.Request(soft_run_id="soft", hard_run_id="hard", order=4)
        deadline = time.monotonic() + 30.0
        while True:  # the published blocks may still be on their way to the estimator
            resp = call_answered(cli, req, "estimate_compliance", attempts=2, timeout_s=60.0)
            if "never received" not in resp.message or time.monotonic() > deadline:
                break
            time.sleep(0.2)
        assert resp.success, resp.message
        return resp.prony

    truth = TABLE_II_AVERAGE
    before = estimate()  # configured radius: Hertz gives E ~ 1/sqrt(R), so 2x too stiff
    assert before.relaxed_modulus_pa == pytest.approx(2.0 * truth.relaxed_modulus_Pa, rel=5e-3)
    result = set_param(probe, "compliance_estimator", "tip_radius_m", radius_m)
    assert result.successful, result.reason
    after = estimate()
    assert after.relaxed_modulus_pa == pytest.approx(truth.relaxed_modulus_Pa, rel=5e-3)
    assert after.instantaneous_modulus_pa == pytest.approx(truth.instantaneous_modulus_Pa, rel=5e-3)


@pytest.mark.parametrize(
    ("name", "param", "value"),
    [
        ("compliance_estimator", "keep_runs", 3),
        ("sim_plant", "sample_rate_hz", 25000.0),
        ("z_piezo_driver", "window_blocks", 2),
    ],
)
def test_parameter_used_only_at_start_is_read_only(name, param, value, processes, probe):
    from nbvs_ros.launch import node_argv

    processes.start(name, node_argv(name, default_config_dir()))
    result = set_param(probe, name, param, value)
    assert not result.successful
    assert param in result.reason and "read-only" in result.reason, result.reason
