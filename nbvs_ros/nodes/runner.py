"""``main()`` plumbing shared by every node executable.

``run_node(NodeClass)`` initialises rclpy from ``sys.argv`` (so ``--ros-args --params-file``
works as with ``ros2 run``), builds the node, spins it on a MultiThreadedExecutor and on
SIGINT/SIGTERM calls the node's ``before_shutdown()`` (e.g. the driver ramps its output to 0 V)
*before* the context goes away.  A :class:`~nbvs_ros.nodes.params.ParameterError` at start-up
is printed as one line and the process exits with status 2.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections.abc import Callable

import rclpy
from rclpy.executors import (
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)
from rclpy.signals import SignalHandlerOptions

from ..procs import die_with_parent
from .params import ParameterError


def run_node(
    factory: Callable[[], object],
    argv: list[str] | None = None,
    num_threads: int = 4,
    until: Callable[[object], bool] | None = None,
    status: Callable[[object], int] | None = None,
) -> int:
    """Spin ``factory()`` until a signal (or ``until(node)`` turns true); exit status.

    ``num_threads=1`` spins a SingleThreadedExecutor: for nodes whose callbacks never block
    it is much faster (rclpy 7.1's MultiThreadedExecutor delivered only ~150 blocks/s of
    80 kB, the single-threaded one every block at 200/s).  ``status(node)`` gives the exit
    status after a normal stop (default 0).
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
    die_with_parent()
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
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
        rclpy.try_shutdown()
        return 0
    try:
        node = factory()
    except ParameterError as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    executor = (
        SingleThreadedExecutor()
        if num_threads == 1
        else MultiThreadedExecutor(num_threads=num_threads)
    )
    executor.add_node(node)
    crashed: list[BaseException] = []
    stopping = threading.Event()
    spin = threading.Thread(target=_spin, args=(executor, crashed, stopping), daemon=True)
    spin.start()
    poll_s = 0.05 if until is not None else 0.2
    try:
        while not stop:
            if not spin.is_alive() or (until is not None and until(node)):
                break
            time.sleep(poll_s)
    finally:
        hook = getattr(node, "before_shutdown", None)
        if hook is not None:
            try:
                hook()
            except Exception as exc:  # noqa: BLE001 - shutdown must go on
                node.get_logger().error(f"shutdown hook failed: {exc}")
        # Stop spinning and *join* the spin thread before destroying anything: a spin thread
        # still inside the wait set at interpreter exit aborts the process (SIGABRT).
        stopping.set()
        executor.shutdown(timeout_sec=2.0)
        spin.join(timeout=5.0)
        if spin.is_alive():
            rclpy.try_shutdown()
            spin.join(timeout=5.0)
        code = 1 if crashed else (status(node) if status is not None else 0)
        node.destroy_node()
        rclpy.try_shutdown()
    return code


def _spin(executor, crashed: list[BaseException], stopping: threading.Event) -> None:
    try:
        executor.spin()
    except (ExternalShutdownException, KeyboardInterrupt):
        pass
    except BaseException as exc:
        if stopping.is_set():
            # rclpy 7.1 can raise InvalidHandle from a callback finishing while the executor
            # is torn down; the node's work is over by then, so this is no crash.
            return
        crashed.append(exc)  # a callback raised while running: the node is broken, exit 1
        raise
