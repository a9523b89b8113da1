"""The ROS way: colcon builds nbvs_msgs and nbvs_ros into a workspace, as on a Jazzy PC.

The interfaces are compiled once per checkout: colcon's build tree is the one
``scripts/bootstrap.py`` compiled nbvs_msgs in (``.venv/.nbvs-build/nbvs_msgs``, its cmake
build of the same CMakeLists.txt).  colcon reconfigures it for the workspace's install
prefix, finds the objects up to date and installs, as a developer's second ``colcon build``
does; a missing tree is built from scratch.  This cut the test from ~190 s to ~6 s of wall.
What is checked is colcon's part: configure, build and install of both packages, the ament
index, the executables where ``ros2 run`` looks, the workspace shadowing the venv.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO

pytestmark = pytest.mark.slow
VENV = Path(sys.prefix)
#: bootstrap.py's build tree: colcon's ``<build base>/nbvs_msgs``.
BOOTSTRAP_BUILD_BASE = VENV / ".nbvs-build"
MSG_PKG = REPO / "msg_schemas" / "nbvs_msgs"


def build_base_for(ws: Path) -> Path:
    """bootstrap.py's build base if its nbvs_msgs tree was configured from this checkout's
    sources (cmake refuses a tree of other sources: a worktree sharing another checkout's
    venv), else a fresh one in the workspace (a full build)."""
    cache = BOOTSTRAP_BUILD_BASE / "nbvs_msgs" / "CMakeCache.txt"
    try:
        lines = cache.read_text().splitlines()
    except OSError:
        return ws / "build"
    home = [ln.split("=", 1)[1] for ln in lines if ln.startswith("CMAKE_HOME_DIRECTORY:")]
    if home and Path(home[0]).resolve() == MSG_PKG.resolve():
        return BOOTSTRAP_BUILD_BASE
    return ws / "build"


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    colcon = VENV / "bin" / "colcon"
    if not colcon.exists():
        pytest.fail("colcon is not in the venv: run scripts/bootstrap.py (requirements.lock)")
    ws = tmp_path_factory.mktemp("colcon_ws")
    base = build_base_for(ws)
    base.mkdir(parents=True, exist_ok=True)
    # Runs sharing this venv take turns on the shared build tree.
    with open(base / ".colcon-test.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            proc = _colcon_build(colcon, ws, base)
        finally:
            # nbvs_ros's own build dir is this test's; nbvs_msgs's stays for the next run
            # (bootstrap.py reconfigures it for the venv before it builds there again).
            shutil.rmtree(base / "nbvs_ros", ignore_errors=True)
    assert proc.returncode == 0, proc.stdout[-4000:]
    assert "Finished <<< nbvs_msgs" in proc.stdout and "Finished <<< nbvs_ros" in proc.stdout
    yield ws
    shutil.rmtree(ws, ignore_errors=True)


def _colcon_build(colcon: Path, ws: Path, base: Path) -> subprocess.CompletedProcess[str]:
    env = {
        **os.environ,
        "PATH": f"{VENV / 'bin'}{os.pathsep}{os.environ['PATH']}",
        # The pip wheels play the role of /opt/ros/jazzy: colcon's dependencies live there.
        "AMENT_PREFIX_PATH": str(VENV),
        "CMAKE_PREFIX_PATH": str(VENV),
    }
    return subprocess.run(
        [
            str(colcon),
            "--log-base",
            str(ws / "log"),
            "build",
            "--paths",
            str(REPO),
            str(MSG_PKG),
            "--build-base",
            str(base),
            "--install-base",
            str(ws / "install"),
            # colcon reconfigures a tree only when the --cmake-args changed, not the
            # install base: the reused tree would install into the last workspace.
            "--cmake-force-configure",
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
