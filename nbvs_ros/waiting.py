"""The one way to wait: for a predicate or a future, with a timeout that names what was awaited.

Every blocking wait of the package (the session's service and action calls, the learner's
runs, the run collector, the sim backend's flow control) goes through :func:`wait_until` or
:func:`wait_future`.  ``check`` runs on every poll and may raise to abort (a dead node, a
shutdown, a cancel); on timeout ``error(message)`` is raised, where ``message`` may be
computed only then (a callable), so it can say how far things got.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable
from typing import Any, TypeVar

from .errors import NbvsError

T = TypeVar("T")


class WaitTimeout(NbvsError, TimeoutError):
    """Nothing happened in time; the message names what was awaited."""


def wait_until(
    ready: Callable[[], T | None],
    timeout_s: float,
    message: str | Callable[[], str],
    *,
    error: Callable[[str], BaseException] = WaitTimeout,
    check: Callable[[], None] | None = None,
    cond: threading.Condition | None = None,
    poll_s: float = 0.1,
) -> T:
    """Return the first truthy value of ``ready()``.

    Parameters
    ----------
    ready : callable
        Polled until it returns something truthy, which is returned.
    timeout_s : float
        Give up after this many seconds (s).
    message : str or callable
        The timeout message (a callable is evaluated only on timeout).
    error : exception class or factory
        Raised as ``error(message)`` on timeout.
    check : callable, optional
        Called before every poll; raise from it to abort the wait.
    cond : threading.Condition, optional
        When given, ``ready`` is evaluated with the condition held and the wait wakes on
        ``notify``; otherwise it sleeps ``poll_s`` between polls.
    poll_s : float
        Longest sleep between polls (s).
    """
    deadline = time.monotonic() + timeout_s
    with cond if cond is not None else contextlib.nullcontext():
        while True:
            if check is not None:
                check()
            value = ready()
            if value:
                return value
            left = deadline - time.monotonic()
            if left <= 0:
                raise error(message() if callable(message) else message)
            if cond is not None:
                cond.wait(min(left, poll_s))
            else:
                time.sleep(min(left, poll_s))


def wait_future(
    future: Any,
    timeout_s: float,
    what: str,
    *,
    error: Callable[[str], BaseException] = WaitTimeout,
    check: Callable[[], None] | None = None,
    poll_s: float = 0.1,
) -> Any:
    """The result of an rclpy (or concurrent) ``future``; ``error`` names ``what`` on timeout."""
    cond = threading.Condition()

    def wake(_f: Any) -> None:
        with cond:
            cond.notify_all()

    future.add_done_callback(wake)
    wait_until(
        future.done,
        timeout_s,
        f"{what}: no answer within {timeout_s:g} s",
        error=error,
        check=check,
        cond=cond,
        poll_s=poll_s,
    )
    return future.result()
