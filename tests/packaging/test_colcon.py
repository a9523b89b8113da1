"""The ROS way: colcon builds nbvs_msgs and nbvs_ros into a workspace, as on a Jazzy PC."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO

pytestmark = pytest.mark.slow
VENV = Path(sys.prefix)


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    colcon = VENV / "bin" / "colcon"
    if not colcon.exists():
        pytest.fail("colcon is not in the venv: run scripts/bootstrap.py (requirements.lock)")
    ws = tmp_path_factory.mktemp("colcon_ws")
    env = {
        **os.environ,
        "PATH": f"{VENV / 'bin'}{os.pathsep}{os.environ['PATH']}",
        # The pip wheels play the role of /opt/ros/jazzy: colcon's dependencies live there.
        "AMENT_PREFIX_PATH": str(VENV),
        "CMAKE_PREFIX_PATH": str(VENV),
    }
    proc = subprocess.run(
        [
            str(colcon),
            "--log-base",
            str(ws / "log"),
            "build",
            "--paths",
            str(REPO),
            str(REPO / "msg_schemas" / "nbvs_msgs"),
            "--build-base",
            str(ws / "build"),
            "--install-base",
            str(ws / "install"),
            "--cmake-args",
            "-DBUILD_TESTING=OFF",
            f"-DPython3_EXECUTABLE={sys.executable}",
        ],
        cwd=ws,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stdout[-4000:]
    assert "Finished <<< nbvs_msgs" in proc.stdout and "Finished <<< nbvs_ros" in proc.stdout
    yield ws
    shutil.rmtree(ws, ignore_errors=True)


def sourced(ws: Path, command: str) -> subprocess.CompletedProcess[str]:
    """Run a shell command after sourcing the workspace, with a minimal environment."""
    env = {"PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", "/tmp")}
    return subprocess.run(
        ["sh", "-c", f". {ws / 'install' / 'setup.sh'} && {command}"],
        env=env,
        cwd=ws,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        timeout=120,
    )


def test_ament_index_and_executables(workspace: Path) -> None:
    inst = workspace / "install"
    for pkg in ("nbvs_msgs", "nbvs_ros"):
        assert (inst / pkg / "share/ament_index/resource_index/packages" / pkg).is_file()
        assert (inst / pkg / "share" / pkg / "package.xml").is_file()
    # ros2 run nbvs_ros <exe> looks exactly here (setup.cfg script_dir).
    exe = inst / "nbvs_ros" / "lib" / "nbvs_ros" / "nbvs"
    assert exe.is_file() and os.access(exe, os.X_OK)
    out = sourced(workspace, f"{exe} --version")
    assert out.returncode == 0 and "nbvs_ros" in out.stdout, out.stdout


def test_workspace_packages_shadow_the_venv(workspace: Path) -> None:
    code = (
        "import nbvs_msgs.msg, nbvs_msgs.srv, nbvs_msgs.action, nbvs_ros; "
        "print(nbvs_msgs.__file__); print(nbvs_ros.__file__); "
        "b = nbvs_msgs.msg.SignalBlock(unit='V'); print(b.unit)"
    )
    out = sourced(workspace, f'{sys.executable} -c "{code}"')
    assert out.returncode == 0, out.stdout
    lines = out.stdout.strip().splitlines()[-3:]
    assert lines[0].startswith(str(workspace / "install" / "nbvs_msgs"))
    assert lines[1].startswith(str(workspace / "install" / "nbvs_ros"))
    assert lines[2] == "V"


def test_the_shipped_config_files_are_installed(workspace: Path) -> None:
    """Every file under config/ (node parameters, rigs, samples) lands in share/nbvs_ros,
    where ``nbvs launch`` looks for it on a colcon install."""
    share = workspace / "install" / "nbvs_ros" / "share" / "nbvs_ros"
    shipped = sorted(
        p.relative_to(REPO).as_posix()
        for p in (REPO / "config").rglob("*")
        if p.is_file() and p.suffix in {".yaml", ".yml", ".md"}
    )
    assert any(s.startswith("config/samples/") for s in shipped), shipped
    missing = [s for s in shipped if not (share / s).is_file()]
    assert not missing, f"not installed by setup.py data_files: {missing}"
