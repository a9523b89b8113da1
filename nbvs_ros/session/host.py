"""The session host: an in-process rclpy node that drives one session through a running graph.

:func:`spun_node` is the one place here that owns an rclpy context, an executor, the spin
thread and their teardown (``nbvs demo``, ``nbvs measure``, ``nbvs calibrate``, ``nbvs map``
and the launcher's death announcer all go through it).  :func:`run_session` runs one
:class:`~nbvs_ros.session.SessionClient` session on such a node.  The liveness checks the
client polls are in :mod:`nbvs_ros.session.liveness`.

Callers set up discovery first (:func:`nbvs_ros.procs.default_discovery`: rcl reads
``ROS_AUTOMATIC_DISCOVERY_RANGE`` at ``rclpy.init``).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from .client import SessionClient
from .options import SessionOptions

#: Executor threads of a session node (service answers, action feedback, subscriptions).
SESSION_THREADS = 4


@contextmanager
def spun_node(domain_id: int, name: str, threads: int = SESSION_THREADS) -> Iterator[Node]:
    """A node ``name`` on its own rclpy context on ``domain_id``, spun in a daemon thread.

    The context installs no rclpy signal handlers: those shut the context down on Ctrl-C
    before a session could cancel its goal and close its bag
    (:func:`nbvs_ros.procs.interrupt_on_termination` turns the signal into
    KeyboardInterrupt instead).  On exit the spin thread is joined before the context goes
    (a spin thread alive at interpreter exit aborts the process), then the node is destroyed
    and the context shut down.

    Parameters
    ----------
    domain_id : int
        DDS domain (0..232).
    name : str
        Node name; the spin thread is ``<name>-spin``.
    threads : int
        Threads of the multi-threaded executor.
    """
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = Node(name, context=ctx)
        ex = MultiThreadedExecutor(num_threads=threads, context=ctx)
        ex.add_node(node)
        stopping = threading.Event()
        spin = threading.Thread(target=_spin, args=(ex, stopping), daemon=True, name=f"{name}-spin")
        spin.start()
        try:
            yield node
        finally:
            stopping.set()
            ex.shutdown(timeout_sec=2.0)
            spin.join(timeout=5.0)
            if spin.is_alive():  # still in the wait set: shutting the context wakes it
                rclpy.try_shutdown(context=ctx)
                spin.join(timeout=5.0)
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def _spin(executor: MultiThreadedExecutor, stopping: threading.Event) -> None:
    try:
        executor.spin()
    except (ExternalShutdownException, KeyboardInterrupt):
        pass
    except BaseException:
        if not stopping.is_set():
            raise
        # rclpy 7.1 can raise InvalidHandle from a callback finishing during teardown.


def run_session(
    domain_id: int,
    check_alive: Callable[[], None],
    opts: SessionOptions,
    holder: dict[str, Any],
    on_report: Callable[[Any], None],
) -> dict:
    """Run one session from an in-process node ``nbvs_session``; the JSON-ready summary.

    Parameters
    ----------
    domain_id : int
        DDS domain of the running graph.
    check_alive : callable
        Raises :class:`~nbvs_ros.session.NodeDied` when a node of the graph has died; polled
        while the session waits.
    opts : SessionOptions
        What to run.
    holder : dict
        Filled while the session runs: ``holder['node']`` is the client node (for liveness
        checks that query the graph; removed before the node goes), ``holder['client']``
        the SessionClient (its ``bag`` is known on failure too).
    on_report : callable
        Called with each MIIC iteration report (nbvs_msgs/IterationReport).

    Raises
    ------
    SessionError
        The session failed (SettingsRefused: its settings do not fit the graph).
    """
    with spun_node(domain_id, "nbvs_session") as node:
        holder["node"] = node
        try:
            client = SessionClient(node, check_alive, say=lambda s: print(s, flush=True))
            holder["client"] = client
            return client.run(opts, on_report)
        finally:
            holder.pop("node", None)
