"""One guard for every service and action callback: a bad request never kills a node.

An exception escaping a callback ends the executor's spin, the node process exits and the
launcher then stops the whole graph.  :func:`guarded_service` and :func:`guarded_action` wrap
the callbacks so that an unexpected exception becomes an answer instead: ``success = false``
and a one-line ``message`` naming the callback and the error, plus one error line in the
node's log (the traceback at debug level).  Expected refusals stay in the callbacks, with
their specific messages; the guard is the net under them.
"""

from __future__ import annotations

import functools
import traceback
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])
MAX_MESSAGE = 400  # characters of the error text kept in a response


def one_line(exc: BaseException) -> str:
    """``Type: text`` of ``exc`` on one line, at most MAX_MESSAGE characters."""
    text = " ".join(str(exc).split()) or "(no message)"
    if len(text) > MAX_MESSAGE:
        text = text[: MAX_MESSAGE - 3] + "..."
    return f"{type(exc).__name__}: {text}"


def _report(node: Any, what: str, exc: BaseException) -> str:
    message = f"{what} failed unexpectedly ({one_line(exc)}); the request was refused"
    try:
        logger = node.get_logger()
        logger.error(message)
        logger.debug("".join(traceback.format_exception(exc)))
    except Exception:  # noqa: BLE001 - logging must not turn the answer into a crash
        pass
    return message


def guarded_service(what: str) -> Callable[[F], F]:
    """Decorate a service callback ``(self, request, response) -> response``."""

    def deco(fn: F) -> F:
        @functools.wraps(fn)
        def wrapper(self: Any, request: Any, response: Any) -> Any:
            try:
                return fn(self, request, response)
            except Exception as exc:  # noqa: BLE001 - the whole point: answer, never die
                response.success = False
                response.message = _report(self, what, exc)
                return response

        wrapper.__nbvs_guarded__ = True  # type: ignore[attr-defined]
        return wrapper  # type: ignore[return-value]

    return deco


def guarded_action(what: str, result_type: Callable[[], Any]) -> Callable[[F], F]:
    """Decorate an action execute callback ``(self, goal_handle) -> result``.

    On an unexpected exception the goal is aborted (if still active) and a
    ``result_type()`` with ``success = false`` and the message is returned.
    """

    def deco(fn: F) -> F:
        @functools.wraps(fn)
        def wrapper(self: Any, handle: Any) -> Any:
            try:
                return fn(self, handle)
            except Exception as exc:  # noqa: BLE001 - the whole point: answer, never die
                result = result_type()
                result.success = False
                result.message = _report(self, what, exc)
                try:
                    if handle.is_active:
                        handle.abort()
                except Exception:  # noqa: BLE001 - already terminal: the result still goes out
                    pass
                return result

        wrapper.__nbvs_guarded__ = True  # type: ignore[attr-defined]
        return wrapper  # type: ignore[return-value]

    return deco
