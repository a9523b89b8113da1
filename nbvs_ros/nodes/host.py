"""One home for hosting rclpy nodes in this process: context, executor, spin thread, teardown.

A :class:`NodeHost` owns (or borrows) an rclpy context, one executor (a
MultiThreadedExecutor, or a SingleThreadedExecutor with ``num_threads=1``) and the thread
that spins it, and tears them down in the one order that works with rclpy 7.1:

1. every hosted node's ``before_shutdown()`` (e.g. the driver ramps its output to 0 V) runs
   while the executor still spins, so the acknowledgements it waits for still arrive;
2. the executor is shut down and the spin thread *joined* (a spin thread still inside the
   wait set at interpreter exit aborts the process with SIGABRT); if it does not stop, the
   context is shut down to wake it;
3. the nodes are destroyed (last added first), the executor's worker threads released;
4. the context is shut down - only if the host created it.

An exception raised by a callback ends the spin (as it ends a node process): it is kept in
:attr:`NodeHost.crashed` and :meth:`NodeHost.check` raises :class:`NodeCrashed` naming it.
rclpy 7.1 can raise ``InvalidHandle`` from a callback finishing while the host is torn down;
the work is over by then, so that is no crash.  The context is initialised without rclpy's
signal handlers (``SignalHandlerOptions.NO``): those would shut the context down on Ctrl-C
before a session could cancel its goal and close its bag; the owner handles signals.

Usage - a client node in a command (``nbvs measure``, ``nbvs map``)::

    with NodeHost(domain_id=domain_id, name="nbvs-session-spin") as host:
        node = host.add(Node("nbvs_session", context=host.context))
        client = SessionClient(node, check_alive, say=print)
        result = client.run(opts, on_report)
    # spin thread joined, node destroyed, context shut down

A best-effort publisher without spinning (the launcher's death announcer)::

    host = NodeHost(domain_id=domain_id)  # raises if rclpy cannot start: caller decides
    node = host.add(Node("nbvs_launch", context=host.context), spin=False)
    ...
    host.close()

Nodes of the package built in-process (every node class takes ``**node_kwargs``)::

    host = NodeHost(context=ctx)  # a borrowed context is left running by close()
    plant = host.add(SimPlant(context=host.context, parameter_overrides=[...]))

A node executable (:func:`nbvs_ros.nodes.runner.run_node`) passes ``args=sys.argv``, so
``--ros-args --params-file`` applies to its node as with ``ros2 run``.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import (
    Executor,
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)
from rclpy.signals import SignalHandlerOptions

from ..errors import NbvsError

#: How long teardown waits for the executor to stop, and for the spin thread to end (s).
EXECUTOR_SHUTDOWN_S = 2.0
SPIN_JOIN_S = 5.0


class NodeCrashed(NbvsError, RuntimeError):
    """A callback of a hosted node raised: the spin ended, as the node's process would."""


class NodeHost:
    """An rclpy context, one executor and its spin thread for nodes in this process.

    Parameters
    ----------
    context
        A context to borrow (already initialised; ``close()`` leaves it running).  None
        (default): a new context is initialised here, on ``domain_id`` with ``args``, and
        shut down by ``close()``.
    domain_id
        DDS domain of a new context (None: ``ROS_DOMAIN_ID`` or 0).
    args
        Command line of a new context (``sys.argv`` for a node executable: its
        ``--ros-args`` apply to every node of the context).  A malformed ``--ros-args``
        raises rclpy's RCLError from here.
    num_threads
        Worker threads of the MultiThreadedExecutor; 1 spins a SingleThreadedExecutor (much
        faster for nodes whose callbacks never block: rclpy 7.1's MultiThreadedExecutor
        delivered only ~150 blocks/s of 80 kB, the single-threaded one every block at 200/s).
    name
        Name of the spin thread (shows in thread dumps).
    """

    def __init__(
        self,
        context: Context | None = None,
        *,
        domain_id: int | None = None,
        args: Sequence[str] | None = None,
        num_threads: int = 4,
        name: str = "nbvs-spin",
    ) -> None:
        self.owns_context = context is None
        if context is None:
            context = Context()
            rclpy.init(
                args=None if args is None else list(args),
                context=context,
                domain_id=domain_id,
                signal_handler_options=SignalHandlerOptions.NO,
            )
        self.context: Context = context
        self.executor: Executor = (
            SingleThreadedExecutor(context=context)
            if num_threads == 1
            else MultiThreadedExecutor(num_threads=num_threads, context=context)
        )
        #: Exceptions that ended the spin (a callback raised); empty while all is well.
        self.crashed: list[BaseException] = []
        self.nodes: list[Any] = []
        self._name = name
        self._stopping = threading.Event()
        self._spin: threading.Thread | None = None
        self._closed = False

    # -- nodes --------------------------------------------------------------------------------
    def add(self, node: Any, *, spin: bool = True) -> Any:
        """Host ``node`` (built on :attr:`context`): spun from now on; returns it.

        ``spin=False`` only keeps it for teardown (a node that publishes but has no callbacks
        to run, e.g. a one-shot announcer); the spin thread starts with the first spun node.
        """
        self.nodes.append(node)
        if spin:
            self.executor.add_node(node)
            if self._spin is None:
                self._spin = threading.Thread(target=self._run, daemon=True, name=self._name)
                self._spin.start()
        return node

    def remove(self, node: Any) -> None:
        """Stop spinning ``node`` and destroy it (as when its process is killed: it leaves the
        graph; no ``before_shutdown``)."""
        if node in self.nodes:
            self.nodes.remove(node)
        self.executor.remove_node(node)
        node.destroy_node()

    # -- health -------------------------------------------------------------------------------
    @property
    def spinning(self) -> bool:
        """The spin thread runs (False before the first node and after a crash or close)."""
        return self._spin is not None and self._spin.is_alive()

    def check(self) -> None:
        """Raise :class:`NodeCrashed` (one line: the callback's exception) if the spin ended
        because a callback raised."""
        if self.crashed:
            exc = self.crashed[0]
            first = str(exc).splitlines()[0] if str(exc) else ""
            raise NodeCrashed(
                f"a callback raised {type(exc).__name__}: {first}; the nodes of this host stopped"
            )

    # -- teardown -----------------------------------------------------------------------------
    def close(self, *, hooks: bool = True) -> None:
        """Tear down in order (see the module docstring); safe to call twice.

        ``hooks``: call each node's ``before_shutdown()`` first (last added first), logging a
        failure and going on.
        """
        if self._closed:
            return
        self._closed = True
        try:
            if hooks:
                for node in reversed(self.nodes):
                    _before_shutdown(node)
            self._stop_spinning()
            for node in reversed(self.nodes):
                try:
                    self.executor.remove_node(node)
                except Exception:  # noqa: BLE001 - never added (spin=False) or gone
                    pass
                node.destroy_node()
            self.nodes.clear()
            pool = getattr(self.executor, "_executor", None)  # MultiThreadedExecutor's pool
            if pool is not None:  # idle workers would otherwise live until interpreter exit
                pool.shutdown(wait=False, cancel_futures=True)
        finally:
            if self.owns_context:
                rclpy.try_shutdown(context=self.context)

    def _stop_spinning(self) -> None:
        self._stopping.set()
        self.executor.shutdown(timeout_sec=EXECUTOR_SHUTDOWN_S)
        if self._spin is None:
            return
        self._spin.join(timeout=SPIN_JOIN_S)
        if self._spin.is_alive():  # still in the wait set: shutting the context wakes it
            rclpy.try_shutdown(context=self.context)
            self._spin.join(timeout=SPIN_JOIN_S)

    def _run(self) -> None:
        try:
            self.executor.spin()
        except (ExternalShutdownException, KeyboardInterrupt):
            pass
        except BaseException as exc:
            if self._stopping.is_set():
                return  # InvalidHandle from a callback finishing during teardown: no crash
            self.crashed.append(exc)
            raise

    def __enter__(self) -> NodeHost:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _before_shutdown(node: Any) -> None:
    hook = getattr(node, "before_shutdown", None)
    if hook is None:
        return
    try:
        hook()
    except Exception as exc:  # noqa: BLE001 - shutdown must go on
        node.get_logger().error(f"shutdown hook failed: {exc}")
