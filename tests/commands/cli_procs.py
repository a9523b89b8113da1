"""Running ``nbvs demo`` / ``nbvs measure`` / ``nbvs launch`` as real processes in tests.

Processes of a graph are found by their DDS domain: every node is started with
``ROS_DOMAIN_ID=<domain>`` in its environment (``/proc/<pid>/environ``), so a test can kill a
node of a demo it only knows the domain of, and count what survives the launcher.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

from nbvs_ros.procs import with_default_sigint

NBVS = str(Path(sys.executable).parent / "nbvs")


def cli_env(**extra: str) -> dict[str, str]:
    """The environment for an ``nbvs`` child: no inherited domain, tree on the path."""
    env = dict(os.environ)
    env.pop("ROS_DOMAIN_ID", None)
    env.update(extra)
    return env


class Cli:
    """One ``nbvs`` process with its output in files (read while it runs)."""

    def __init__(
        self, args: list[str], cwd: Path, env: dict[str, str] | None = None, tag: str = "nbvs"
    ) -> None:
        self.out_path = cwd / f"{tag}.out"
        self.err_path = cwd / f"{tag}.err"
        self._out = self.out_path.open("wb")
        self._err = self.err_path.open("wb")
        env = env if env is not None else cli_env()
        self.popen = subprocess.Popen(  # SIGINT at its default, as in a foreground terminal
            with_default_sigint([NBVS, *args], env),
            cwd=cwd,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=self._out,
            stderr=self._err,
        )

    @property
    def pid(self) -> int:
        return self.popen.pid

    def stdout(self) -> str:
        return self.out_path.read_text(errors="replace")

    def stderr(self) -> str:
        return self.err_path.read_text(errors="replace")

    def output(self) -> str:
        return f"--- stdout\n{self.stdout()[-3000:]}\n--- stderr\n{self.stderr()[-3000:]}"

    def wait_for(self, pattern: str, timeout_s: float) -> re.Match[str]:
        """The first match of ``pattern`` in stdout+stderr; AssertionError on timeout/exit."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            m = re.search(pattern, self.stdout() + self.stderr())
            if m:
                return m
            if self.popen.poll() is not None:
                m = re.search(pattern, self.stdout() + self.stderr())
                if m:
                    return m
                raise AssertionError(
                    f"nbvs exited ({self.popen.returncode}) before {pattern!r}:\n{self.output()}"
                )
            time.sleep(0.1)
        raise AssertionError(f"no {pattern!r} within {timeout_s:g} s:\n{self.output()}")

    def wait(self, timeout_s: float) -> int:
        try:
            return self.popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise AssertionError(
                f"nbvs still running after {timeout_s:g} s:\n{self.output()}"
            ) from None

    def close(self) -> None:
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait()
        self._out.close()
        self._err.close()


def domain_of(cli: Cli, timeout_s: float = 60.0) -> int:
    return int(cli.wait_for(r"DDS domain (\d+)", timeout_s).group(1))


def domain_pids(domain_id: int) -> dict[int, str]:
    """pid -> command line of every live process (ours) with ROS_DOMAIN_ID=domain_id."""
    tag = f"ROS_DOMAIN_ID={domain_id}".encode()
    found: dict[int, str] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            if entry.stat().st_uid != os.getuid():
                continue
            env = (entry / "environ").read_bytes().split(b"\0")
            if tag not in env:
                continue
            if (entry / "stat").read_text().rsplit(")", 1)[1].split()[0] == "Z":
                continue
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            continue
        found[int(entry.name)] = cmd
    return found


def node_pid(domain_id: int, node: str, timeout_s: float = 30.0) -> int:
    """The pid of node executable ``node`` running on ``domain_id``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for pid, cmd in domain_pids(domain_id).items():
            if f"/{node} " in cmd or cmd.endswith(f"/{node}"):
                return pid
        time.sleep(0.2)
    raise AssertionError(f"no {node} process on domain {domain_id}: {domain_pids(domain_id)}")


def survivors(domain_id: int, within_s: float) -> dict[int, str]:
    """Processes of ``domain_id`` still alive after waiting up to ``within_s`` for them to go."""
    deadline = time.monotonic() + within_s
    left = domain_pids(domain_id)
    while left and time.monotonic() < deadline:
        time.sleep(0.2)
        left = domain_pids(domain_id)
    return left


def kill_domain(domain_id: int) -> None:
    """Clean-up after a test: SIGKILL whatever of the domain is left."""
    for pid in domain_pids(domain_id):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def session_events(bag_dir: Path) -> list[dict]:
    """The JSON session events (/nbvs/session) recorded in a bag, in order."""
    from nbvs_ros.bag.cdr import deserialize
    from nbvs_ros.bag.reader import BagReader
    from nbvs_ros.graph import Topics

    return [
        json.loads(deserialize(typ, data).data)
        for topic, typ, _t, data in BagReader(bag_dir).messages()
        if topic == Topics.SESSION
    ]
