"""Starting the real node graph (one process per node) for tests, and talking to it."""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from nbvs_ros.launch import start_graph
from nbvs_ros.procs import ProcessGroup, ros_env
from nbvs_ros.session import NodeDied, SessionClient, SessionError, SessionOptions
from tests.backends.simdaq_proc import start_sim_daq


class Graph:
    """A running graph plus the in-process session client of the test."""

    def __init__(
        self,
        domain_id: int,
        node,
        config_dir: Path | None = None,
        workdir: Path | None = None,
        *,
        rig: tuple[str, ...] | None = None,
        overrides: Mapping[str, Mapping[str, Any]] | None = None,
    ) -> None:
        import tempfile

        self.lines: list[str] = []
        # The nodes' working directory: the recorder writes ./bags/<session id> there.
        self.workdir = Path(workdir or tempfile.mkdtemp(prefix="nbvs-graph-"))
        self.group: ProcessGroup = start_graph(
            domain_id,
            sim=True,
            config_dir=config_dir,
            sink=self.lines.append,
            cwd=self.workdir,
            rig=rig,
            overrides=overrides,
            overrides_dir=self.workdir / "params" if overrides else None,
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


class DaqGraph(Graph):
    """The graph on the NI-DAQmx path: ``nbvs sim-daq`` (a separate process with ``flags``,
    e.g. ``--fault underflow@30000``) plus daq_rig and xy_stage (backend daq) in sim_plant's
    place, both talking to it over gRPC through the real nidaqmx library.

    The device is not a node: its death is no ``NodeDied`` (the session must learn it from
    daq_rig's DAQ fault).  ``stop`` reaps the graph and the device; the device runs on the
    test's ROS_DOMAIN_ID, so the orphan check of ``tests/conftest.py`` sees it too.
    """

    def __init__(
        self,
        domain_id: int,
        node,
        *flags: str,
        overrides: Mapping[str, Mapping[str, Any]] | None = None,
        workdir: Path | None = None,
    ) -> None:
        self.domain_id = domain_id
        self.daq = start_sim_daq(*flags, env=ros_env(domain_id))
        addr = self.daq.address
        merged: dict[str, dict[str, Any]] = {
            "daq_rig": {"grpc_address": addr},
            "xy_stage": {"backend": "daq", "grpc_address": addr},
        }
        for name, params in (overrides or {}).items():
            merged.setdefault(name, {}).update(params)
        try:
            super().__init__(
                domain_id, node, workdir=workdir, rig=("daq_rig", "xy_stage"), overrides=merged
            )
        except BaseException:
            self.daq.stop()
            raise

    def restart_daq(self, *flags: str) -> None:
        """A new device on the same port (the old one must be dead): the board is back."""
        assert not self.daq.alive()
        self.daq.stop()
        self.daq = start_sim_daq(*flags, env=ros_env(self.domain_id), port=self.daq.port)

    def stop(self) -> dict[str, int]:
        try:
            codes = self.group.stop()
        finally:
            # after the nodes (they clear their tasks at shutdown); a dead device is reaped
            daq_code = self.daq.stop()
        codes["sim-daq"] = daq_code
        return codes

    def pids(self) -> list[int]:
        return super().pids() + [self.daq.child.popen.pid]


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
