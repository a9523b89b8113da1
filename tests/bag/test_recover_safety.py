"""``nbvs bag recover`` must never make things worse: it refuses a bag that is still being
recorded (the writer's flock)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from nbvs_ros.bag import BagReader

from . import REPO

pytestmark = pytest.mark.fault

N_MESSAGES = 40

LIVE_WRITER = """
import sys, time
sys.path.insert(0, {repo!r})
from rclpy.serialization import serialize_message
from std_msgs.msg import String
from nbvs_ros.bag import BagWriter
w = BagWriter({bag!r})
w.add_topic("/nbvs/session", "std_msgs/msg/String")
for i in range({n}):
    w.write("/nbvs/session", serialize_message(String(data=f"event {{i}}")), 1000 + i)
w.flush()
print("ready", flush=True)
time.sleep(600)
"""


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "nbvs_ros.commands.bag", *args],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )


def _snapshot(d: Path) -> dict[str, bytes]:
    """Every file under ``d`` (recursively, hidden ones too) with its bytes."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _one_error_line(proc: subprocess.CompletedProcess[str]) -> str:
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    return lines[0]


def test_recover_refuses_a_bag_that_is_being_recorded(tmp_path: Path) -> None:
    d = tmp_path / "live"
    child = subprocess.Popen(
        [sys.executable, "-c", LIVE_WRITER.format(repo=str(REPO), bag=str(d), n=N_MESSAGES)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "ready", child.stderr.read()  # type: ignore[union-attr]
        before = _snapshot(d)
        assert "live_0.mcap" in before and "live_0.mcap.progress" in before

        proc = _cli("recover", str(d))
        assert _snapshot(d) == before  # nothing renamed, nothing written
        line = _one_error_line(proc)
        assert f"being recorded by PID {child.pid}" in line
        assert "stop the recorder or wait for the session to end" in line

        info = _cli("info", str(d))  # info still works, and says why not to recover now
        assert info.returncode == 0 and "being recorded" in info.stdout
        assert f"PID {child.pid}" in info.stdout
        assert _snapshot(d) == before
    finally:
        child.kill()  # SIGKILL: the kernel releases the writer's lock
        child.wait(timeout=30)
        for stream in (child.stdout, child.stderr):
            if stream is not None:
                stream.close()
    assert child.returncode == -signal.SIGKILL

    proc = _cli("recover", str(d))
    assert proc.returncode == 0, proc.stderr
    assert f"total: {N_MESSAGES} messages recovered" in proc.stdout
    fixed = BagReader(d, warn=False)
    assert fixed.complete and fixed.counts == {"/nbvs/session": N_MESSAGES}
    assert (d / "live_0.mcap.damaged").read_bytes() == before["live_0.mcap"]
