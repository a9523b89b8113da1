"""``main()`` plumbing shared by every node executable.

``run_node(NodeClass)`` initialises rclpy from ``sys.argv`` (so ``--ros-args --params-file``
works as with ``ros2 run``), builds the node on a :class:`~nbvs_ros.nodes.host.NodeHost`
(context, executor, spin thread and their teardown) and on SIGINT/SIGTERM lets the host call
the node's ``before_shutdown()`` (e.g. the driver ramps its output to 0 V) *before* the
context goes away.  A :class:`~nbvs_ros.nodes.params.ParameterError` at start-up is printed
as one line and the process exits with status 2.
"""

from __future__ import annotations

import faulthandler
import signal
import sys
import time
from collections.abc import Callable
from typing import Any

from ..procs import DUMP_STACKS_SIGNAL, die_with_parent
from .host import NodeHost
from .params import ParameterError


def run_node(
    factory: Callable[..., Any],
    argv: list[str] | None = None,
    num_threads: int = 4,
    until: Callable[[Any], bool] | None = None,
    status: Callable[[Any], int] | None = None,
    **node_kwargs: Any,
) -> int:
    """Spin ``factory(context=..., **node_kwargs)`` until a signal (or ``until(node)``).

    Parameters
    ----------
    factory
        The node class (or any callable taking rclpy ``Node`` keywords).
    argv
        Command line (default ``sys.argv``); its ``--ros-args`` apply to the node.
    num_threads
        Executor threads; 1 spins a SingleThreadedExecutor (see :class:`NodeHost`).
    until
        Polled every 0.05 s: the node is done when it returns true.
    status
        The exit status after a normal stop (default 0).
    **node_kwargs
        Further ``rclpy.node.Node`` keywords (``parameter_overrides``, ...).

    Returns
    -------
    int
        0 after a normal stop, 1 if a callback raised, 2 for bad ``--ros-args`` or
        parameters, else ``status(node)``.
    """
    args = sys.argv if argv is None else argv
    # A plain flag, polled below: a handler that takes a lock (threading.Event.set) can block
    # forever on the lock held by the very thread it interrupted (seen: nodes orphaned after
    # SIGKILL of the launcher, their SIGTERM handler stuck).
    stop: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        stop.append(signum)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    # SIGUSR1: every thread's stack to stderr, from the signal handler itself (works while the
    # main thread is stuck in C); nbvs launch sends it to a node that does not stop in time.
    faulthandler.register(DUMP_STACKS_SIGNAL, all_threads=True)
    die_with_parent()
    try:
        host = NodeHost(args=args, num_threads=num_threads, name="nbvs-node-spin")
    except Exception as exc:  # noqa: BLE001 - rcl's RCLError: a malformed --ros-args
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(
            f"error: cannot start: {first}; quote string values in --ros-args, e.g. "
            "-p grpc_address:=\"'127.0.0.1:31763'\"",
            file=sys.stderr,
            flush=True,
        )
        return 2
    if stop:  # signalled while starting up (e.g. the launcher died)
        host.close()
        return 0
    try:
        node = host.add(factory(context=host.context, **node_kwargs))
    except ParameterError as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        host.close()
        return 2
    except BaseException:  # a bug: its traceback, and the context still goes down cleanly
        host.close()
        raise
    poll_s = 0.05 if until is not None else 0.2
    try:
        while not stop:
            if not host.spinning or (until is not None and until(node)):
                break
            time.sleep(poll_s)
    finally:
        host.close()
    if host.crashed:
        return 1  # a callback raised while running: the node is broken
    return status(node) if status is not None else 0
