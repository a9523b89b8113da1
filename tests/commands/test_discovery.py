"""Discovery stays on this host by default, for every process the project starts and for its
own session client; an explicit ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is respected."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from nbvs_ros.procs import ros_env
from tests.commands.cli_procs import Cli, cli_env, kill_domain, node_pid

VAR = "ROS_AUTOMATIC_DISCOVERY_RANGE"

# Runs the real ``nbvs measure`` in a child interpreter; rclpy.init (where rcl reads the
# variable) is wrapped to print the value it would read, then the session is interrupted.
PROBE = """
import os, sys, rclpy
def init(**kw):
    print("AT-INIT", os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE"), flush=True)
    raise KeyboardInterrupt
rclpy.init = init
from nbvs_ros.cli import main
sys.exit(main(["measure", "--no-report"]))
"""


def _client_range(env: dict[str, str]) -> str:
    out = subprocess.run(
        [sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 130, out.stdout + out.stderr
    assert "Traceback" not in out.stderr, out.stderr
    return next(ln.split()[1] for ln in out.stdout.splitlines() if ln.startswith("AT-INIT"))


@pytest.mark.ros
def test_session_client_defaults_to_localhost() -> None:
    env = cli_env(ROS_DOMAIN_ID="0")
    env.pop(VAR, None)
    assert _client_range(env) == "LOCALHOST"
    env[VAR] = "SUBNET"
    assert _client_range(env) == "SUBNET"


def test_ros_env_defaults_and_respects() -> None:
    assert ros_env(7, base={})[VAR] == "LOCALHOST"
    assert ros_env(7, base={VAR: ""})[VAR] == "LOCALHOST"
    assert ros_env(7, base={VAR: "SUBNET"})[VAR] == "SUBNET"


def _environ(pid: int) -> dict[str, str]:
    raw = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
    return dict(kv.decode().split("=", 1) for kv in raw if b"=" in kv)


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("given", [None, "SUBNET"])
def test_launched_nodes_discovery(tmp_path: Path, domain_id: int, given: str | None) -> None:
    env = cli_env(ROS_DOMAIN_ID=str(domain_id))
    env.pop(VAR, None)
    if given is not None:
        env[VAR] = given
    launch = Cli(["launch", "--domain-id", str(domain_id)], tmp_path, env, "launch")
    try:
        pid = node_pid(domain_id, "trajectory_server", 60)
        assert _environ(pid)[VAR] == (given or "LOCALHOST")
    finally:
        launch.close()
        kill_domain(domain_id)
