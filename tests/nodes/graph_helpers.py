"""Starting the real node graph (one process per node) for tests, and talking to it."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

from nbvs_ros.launch import start_graph
from nbvs_ros.procs import ProcessGroup
from nbvs_ros.session import NodeDied, SessionClient, SessionError, SessionOptions


class Graph:
    """A running graph plus the in-process session client of the test."""

    def __init__(
        self, domain_id: int, node, config_dir: Path | None = None, workdir: Path | None = None
    ) -> None:
        import tempfile

        self.lines: list[str] = []
        # The nodes' working directory: the recorder writes ./bags/<session id> there.
        self.workdir = Path(workdir or tempfile.mkdtemp(prefix="nbvs-graph-"))
        self.group: ProcessGroup = start_graph(
            domain_id, sim=True, config_dir=config_dir, sink=self.lines.append, cwd=self.workdir
        )
        self.client = SessionClient(node, self.check_alive, say=self.lines.append)

    def check_alive(self) -> None:
        dead = self.group.first_dead()
        if dead is not None:
            raise NodeDied(f"node {dead.name} died (exit status {dead.returncode})", (dead.name,))

    def child(self, name: str):
        return next(c for c in self.group.children if c.name == name)

    def log(self, name: str) -> str:
        return "\n".join(self.child(name).lines)

    def kill(self, name: str) -> None:
        os.kill(self.child(name).popen.pid, signal.SIGKILL)

    def stop(self) -> dict[str, int]:
        return self.group.stop()

    def pids(self) -> list[int]:
        return [c.popen.pid for c in self.group.children]


def run_session_in_thread(graph: Graph, opts: SessionOptions):
    """Start ``graph.client.run`` in a thread; returns (thread, box) with box result/error."""
    box: dict = {"reports": []}

    def target() -> None:
        try:
            box["result"] = graph.client.run(opts, box["reports"].append)
        except SessionError as exc:
            box["error"] = str(exc)
            box["error_t"] = time.monotonic()

    th = threading.Thread(target=target, daemon=True)
    th.start()
    return th, box


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead for our purposes
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except FileNotFoundError:
        return False
