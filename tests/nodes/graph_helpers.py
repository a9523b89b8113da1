"""Starting the real node graph for tests and talking to it: :class:`Graph` (one process per
node, as ``nbvs launch``) and :class:`InProcGraph` (the same node classes built in the test's
process, on its context and one executor with the test's own client node)."""

from __future__ import annotations

import importlib
import inspect
import os
import signal
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import Log
from rclpy.context import Context
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from nbvs_ros.graph import LIFECYCLE_NODES, NODE_NAMES
from nbvs_ros.launch import default_config_dir, params_file, start_graph
from nbvs_ros.nodes.host import NodeHost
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


# ----------------------------------------------------------------------- in-process nodes

#: rcl's /rosout publisher QoS (reliable, transient local, depth 1000): a reader made before
#: the nodes gets every line they log.
ROSOUT_QOS = QoSProfile(
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def node_class(name: str) -> type:
    """The node class of registry node ``name``: the one rclpy Node subclass defined in
    ``nbvs_ros.nodes.<name>`` (what its ``main()`` runs)."""
    if name not in NODE_NAMES:
        raise ValueError(f"unknown node {name!r}; the registry has {', '.join(NODE_NAMES)}")
    module = importlib.import_module(f"nbvs_ros.nodes.{name}")
    found = [
        cls
        for _, cls in inspect.getmembers(module, inspect.isclass)
        if issubclass(cls, Node) and cls.__module__ == module.__name__
    ]
    assert len(found) == 1, f"nbvs_ros.nodes.{name} defines {len(found)} node classes"
    return found[0]


class InProcGraph:
    """Nodes of the package built in this process: one executor, the test's client node on it.

    Each node is built as its executable builds it - with ``--params-file
    <config_dir>/<node>.yaml`` (rcl parses it: the same file, the same rules) - plus
    ``overrides`` as ``parameter_overrides`` (they win, as ``-p`` does).  Managed nodes stay
    unconfigured, as ``nbvs launch`` starts them (the session configures and activates them
    over their ``change_state`` services); ``activate=`` does it directly, in registry order.
    What the nodes log is read from ``/rosout`` (:meth:`log`); a callback that raises ends the
    spin as it would end the node's process (:meth:`check_alive` raises NodeDied).
    ``close()`` runs every node's ``before_shutdown`` and tears down as ``run_node`` does.
    """

    def __init__(self, context: Context, *, num_threads: int = 8) -> None:
        self.context = context
        self.host = NodeHost(context=context, num_threads=num_threads, name="test-inproc-spin")
        self.nodes: dict[str, Node] = {}
        self._log_lock = threading.Condition()
        self._logs: dict[str, list[str]] = {}
        #: The test's own node: subscriptions, publishers, clients of the test.
        self.client = self.add_client("inproc_test")
        self.client.create_subscription(Log, "/rosout", self._on_log, ROSOUT_QOS)

    # -- building -------------------------------------------------------------------------
    def start(
        self,
        *names: str,
        overrides: Mapping[str, Mapping[str, Any]] | None = None,
        config_dir: Path | None = None,
        activate: Iterable[str] = (),
    ) -> dict[str, Node]:
        """Build registry nodes ``names`` (in registry order) on this graph; returns them.

        ``overrides``: ``{node: {parameter: value}}`` over the config dir's files (a node not
        started is refused, as by ``start_graph``).  ``config_dir``: None = the repository's
        ``config/``.  A node that refuses its parameters raises ParameterError from here.
        """
        unknown = sorted(set(overrides or {}) - set(names))
        if unknown:
            raise ValueError(f"parameter overrides for {', '.join(unknown)}, not started here")
        cdir = Path(config_dir) if config_dir is not None else default_config_dir()
        built = {}
        for name in sorted(names, key=NODE_NAMES.index):
            values = dict((overrides or {}).get(name, {}))
            node = node_class(name)(
                context=self.context,
                cli_args=["--ros-args", "--params-file", str(params_file(name, cdir))],
                parameter_overrides=[Parameter(k, value=v) for k, v in values.items()],
            )
            built[name] = self.nodes[name] = self.host.add(node)
        for name in sorted(activate, key=NODE_NAMES.index):
            self.activate(name)
        return built

    def activate(self, name: str) -> None:
        """Configure and activate managed node ``name`` (as the session does, directly)."""
        assert name in LIFECYCLE_NODES, f"{name} is not a managed node"
        node = self.nodes[name]
        for step in (node.trigger_configure, node.trigger_activate):
            outcome = step()
            assert outcome == TransitionCallbackReturn.SUCCESS, f"{name} {step.__name__}: {outcome}"

    def build_later(self, delay_s: float, *names: str, **kw: Any) -> threading.Thread:
        """Build ``names`` after ``delay_s`` in a thread (a node still starting up); the
        thread is returned to join."""

        def later() -> None:
            time.sleep(delay_s)
            self.start(*names, **kw)

        th = threading.Thread(target=later, daemon=True, name="build-later")
        th.start()
        return th

    def add_client(self, name: str) -> Node:
        """Another client node of the test on the same executor (e.g. a second session)."""
        return self.host.add(Node(name, context=self.context))

    def remove(self, node: Node) -> None:
        """Take ``node`` out of the graph at once (as when its process is SIGKILLed)."""
        self.nodes = {k: v for k, v in self.nodes.items() if v is not node}
        self.host.remove(node)

    # -- watching ---------------------------------------------------------------------------
    def check_alive(self) -> None:
        """NodeDied naming the hosted nodes if a callback raised (the spin ended)."""
        if self.host.crashed:
            names = tuple(self.nodes)
            exc = self.host.crashed[0]
            raise NodeDied(
                f"a callback raised {type(exc).__name__}: {exc}; nodes {', '.join(names)} stopped",
                names,
            )

    def session_client(self, say: Callable[[str], None] = lambda _s: None) -> SessionClient:
        """A SessionClient on the test's client node, failing when a hosted node crashed."""
        return SessionClient(self.client, self.check_alive, say=say)

    def _on_log(self, msg: Log) -> None:
        with self._log_lock:
            self._logs.setdefault(msg.name, []).append(msg.msg)
            self._log_lock.notify_all()

    def log(self, name: str) -> str:
        """Every line node ``name`` has logged so far (its /rosout messages), joined."""
        with self._log_lock:
            return "\n".join(self._logs.get(name, []))

    def wait_log(self, name: str, text: str, timeout_s: float = 30.0, count: int = 1) -> str:
        """The log of ``name`` once it contains ``text`` ``count`` times (/rosout is
        asynchronous); the log as it is after ``timeout_s`` otherwise (the caller's assertion
        names what is missing)."""
        deadline = time.monotonic() + timeout_s
        with self._log_lock:
            while True:
                joined = "\n".join(self._logs.get(name, []))
                left = deadline - time.monotonic()
                if joined.count(text) >= count or left <= 0:
                    return joined
                self._log_lock.wait(min(left, 0.2))

    def close(self) -> None:
        """Every node's ``before_shutdown``, then the host's teardown (the context stays)."""
        self.host.close()
