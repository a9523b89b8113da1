"""Shared fixtures: every ROS test gets its own DDS domain, context and executor thread."""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

# Discovery stays on this host for everything the tests start (in-process and children).
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from nbvs_ros.procs import ProcessGroup, allocate_domain_id, ros_env  # noqa: E402


@pytest.fixture
def domain_id() -> Iterator[int]:
    """A DDS domain id no other test or test run on this machine is using."""
    with allocate_domain_id() as lease:
        yield lease.domain_id


@pytest.fixture
def ros_context(domain_id: int):
    """An initialised ``rclpy.Context`` on the test's own domain; shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        yield ctx
    finally:
        if ctx.ok():
            rclpy.shutdown(context=ctx)


@pytest.fixture
def executor(ros_context):
    """A MultiThreadedExecutor spinning in a background thread; nodes added by the test."""
    from rclpy.executors import MultiThreadedExecutor

    ex = MultiThreadedExecutor(num_threads=4, context=ros_context)
    thread = threading.Thread(target=ex.spin, daemon=True, name="test-executor")
    thread.start()
    try:
        yield ex
    finally:
        for node in list(ex.get_nodes()):
            ex.remove_node(node)
            node.destroy_node()
        ex.shutdown(timeout_sec=2.0)
        thread.join(timeout=5.0)


@pytest.fixture
def processes(domain_id: int) -> Iterator[ProcessGroup]:
    """Start child processes on the test's domain; all are reaped when the test ends."""
    group = ProcessGroup(env=ros_env(domain_id))
    try:
        yield group
    finally:
        group.stop()


@pytest.fixture(scope="session")
def demo_run(tmp_path_factory):
    """One ``nbvs demo`` in a scratch directory: (work dir, session JSON, bag dir, report)."""
    import json
    import subprocess

    work = tmp_path_factory.mktemp("demo")
    nbvs = str(Path(sys.executable).parent / "nbvs")
    out = subprocess.run(
        [nbvs, "demo", "--json", str(work / "session.json")],
        cwd=work,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    result = json.loads((work / "session.json").read_text())
    return work, result, Path(result["bag"]), work / result["report"]
