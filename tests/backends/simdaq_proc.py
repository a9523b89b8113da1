"""Start the project's simulated NI-DAQmx device, ``nbvs sim-daq``, as a process for tests.

Runs this worktree's code (``python -m nbvs_ros.cli sim-daq --port 0 --verbose ...``) in
its own process group (a :class:`~nbvs_ros.procs.ProcessGroup`: reaped on every path); the
``--verbose`` log (one ``sim-daq DEBUG <Rpc>`` line per RPC received) is kept whole, so a
test can count the RPCs the device received.  Pass ``env=ros_env(domain_id)`` in ROS tests
so the orphan check of ``tests/conftest.py`` sees the device too.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from nbvs_ros.procs import Child, ProcessGroup

REPO = Path(__file__).resolve().parents[2]
READY = "sim-daq: listening on "


@dataclass
class SimDaq:
    group: ProcessGroup
    child: Child
    address: str
    #: (time.monotonic() when it arrived, line) of every output line
    stamped: list[tuple[float, str]]

    @property
    def lines(self) -> list[str]:
        return self.child.lines

    def log(self) -> str:
        return "\n".join(self.child.lines)

    def rpcs(self, name: str) -> int:
        """How many ``name`` RPCs the device received so far."""
        want = f"sim-daq DEBUG {name}"
        return sum(1 for line in list(self.child.lines) if line == want)

    def rpcs_equal(self, a: str, b: str, timeout_s: float = 5.0) -> bool:
        """Whether the counts of RPCs ``a`` and ``b`` become equal within ``timeout_s``: the
        log reaches us through a pipe and a pump thread, so the last lines may lag."""
        deadline = time.monotonic() + timeout_s
        while self.rpcs(a) != self.rpcs(b):
            if time.monotonic() > deadline:
                return False
            time.sleep(0.05)
        return True

    def first(self, needle: str) -> float | None:
        """When the first line containing ``needle`` arrived (time.monotonic()), or None."""
        return next((t for t, line in list(self.stamped) if needle in line), None)

    @property
    def port(self) -> int:
        return int(self.address.rsplit(":", 1)[1])

    def alive(self) -> bool:
        return self.child.returncode is None

    def kill(self) -> None:
        """SIGKILL the device's process group (a crashed board / server) and reap it."""
        if self.child.returncode is None:
            try:
                os.killpg(self.child.popen.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self.child.popen.wait(timeout=10)

    def stop(self) -> int:
        """Stop it (SIGINT, escalating) and return its exit status."""
        return self.group.stop(grace_s=5.0)["sim-daq"]


def start_sim_daq(
    *flags: str, env: dict[str, str] | None = None, port: int = 0, timeout_s: float = 30.0
) -> SimDaq:
    """``nbvs sim-daq --port PORT --verbose FLAGS`` started and listening: a :class:`SimDaq`."""
    child_env = dict(os.environ if env is None else env)
    child_env["PYTHONPATH"] = str(REPO) + os.pathsep + child_env.get("PYTHONPATH", "")
    child_env.setdefault("PYTHONUNBUFFERED", "1")
    stamped: list[tuple[float, str]] = []
    prefix = "[sim-daq] "
    group = ProcessGroup(
        env=child_env,
        keep_lines=10**7,
        sink=lambda line: stamped.append((time.monotonic(), line[len(prefix) :])),
    )
    argv = [sys.executable, "-m", "nbvs_ros.cli", "sim-daq", "--port", str(port), "--verbose"]
    if not any(f.startswith("--stall-underflow-s") for f in flags):
        # A test process stalled > 1 s on a loaded machine is not the underflow under test.
        argv += ["--stall-underflow-s", "5"]
    child = group.start("sim-daq", argv + list(flags), cwd=REPO)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        ready = next((ln for ln in list(child.lines) if ln.startswith(READY)), None)
        if ready is not None:
            return SimDaq(group, child, ready[len(READY) :].strip(), stamped)
        if child.returncode is not None:
            break
        time.sleep(0.02)
    group.stop(grace_s=2.0)
    raise RuntimeError(f"nbvs sim-daq did not start: {child.lines[-5:]}")
