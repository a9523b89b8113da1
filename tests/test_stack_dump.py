"""A child that does not stop leaves its threads' stacks before it is killed.

``ProcessGroup.stop(dump_signal=DUMP_STACKS_SIGNAL)`` (what ``nbvs launch`` does) sends the
signal to a child still alive after SIGINT and SIGTERM, then SIGKILLs it; every node
(``nodes.runner.run_node``) writes all its threads' stacks on that signal and goes on.

Truths: Python's own faulthandler output (the name of the function the child is stuck in), the
exit status the kernel reports (-SIGKILL), and a real node process still alive after the dump.
"""

from __future__ import annotations

import os
import re
import signal
import sys
import time
from pathlib import Path

import pytest

from nbvs_ros.procs import DUMP_STACKS_SIGNAL, ProcessGroup, ros_env

#: A child that ignores SIGINT and SIGTERM and sits in a named function.
STUCK = """
import faulthandler, signal, time
faulthandler.register(signal.SIGUSR1, all_threads=True)
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.signal(signal.SIGTERM, signal.SIG_IGN)
def stuck_in_here():
    print("ready", flush=True)
    time.sleep(600)
stuck_in_here()
"""


def _wait_for(child, pattern: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if any(re.search(pattern, line) for line in list(child.lines)):
            return
        time.sleep(0.05)
    raise AssertionError(f"{pattern!r} not in {child.lines[-20:]}")


def test_a_child_that_ignores_the_stop_leaves_its_stacks_then_is_killed() -> None:
    said: list[str] = []
    group = ProcessGroup(sink=said.append)
    child = group.start("stuck", [sys.executable, "-c", STUCK])
    _wait_for(child, r"^ready$", 30)
    codes = group.stop(grace_s=0.5, dump_signal=DUMP_STACKS_SIGNAL)
    assert codes == {"stuck": -signal.SIGKILL}
    text = "\n".join(child.lines)
    assert "did not stop within 1 s of SIGINT and SIGTERM" in text, text
    assert re.search(r'File ".*", line \d+ in stuck_in_here', text), text
    assert any(line.startswith("[stuck] ") and "stuck_in_here" in line for line in said), said


def test_without_a_dump_signal_nothing_is_sent_before_the_kill() -> None:
    group = ProcessGroup()
    child = group.start("stuck", [sys.executable, "-c", STUCK])
    _wait_for(child, r"^ready$", 30)
    assert group.stop(grace_s=0.3) == {"stuck": -signal.SIGKILL}
    assert not any("stuck_in_here" in line for line in child.lines), child.lines


@pytest.mark.ros
def test_a_node_writes_its_stacks_on_the_signal_and_keeps_running(domain_id: int) -> None:
    exe = str(Path(sys.executable).parent / "trajectory_server")
    group = ProcessGroup(env=ros_env(domain_id))
    try:
        child = group.start("trajectory_server", [exe])
        _wait_for(child, r"ready: /nbvs/generate_trajectory", 60)
        os.kill(child.popen.pid, DUMP_STACKS_SIGNAL)
        _wait_for(child, r"Thread 0x[0-9a-f]+", 10)
        _wait_for(child, r'File ".*runner\.py", line \d+ in run_node', 10)
        time.sleep(0.5)
        assert child.returncode is None, "the node died of the stack dump"
    finally:
        codes = group.stop()
    assert codes == {"trajectory_server": 0}, child.lines[-20:]
