"""Parameters that would silently not apply: unknown keys, missing params files, runtime sets."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from nbvs_ros.graph import LAUNCHED_NODES
from nbvs_ros.launch import default_config_dir, node_executable
from nbvs_ros.procs import ros_env

pytestmark = pytest.mark.ros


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


def test_known_parameters_and_ros_internal_ones_start(domain_id, tmp_path):
    # The shipped file plus use_sim_time: the node comes up (and is then stopped by the test).
    params = tmp_path / "trajectory_server.yaml"
    text = (default_config_dir() / "trajectory_server.yaml").read_text()
    params.write_text(text + "    use_sim_time: false\n")
    argv = [node_executable("trajectory_server"), "--ros-args", "--params-file", str(params)]
    proc = subprocess.Popen(argv, env=ros_env(domain_id), stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(6.0)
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
