"""Opt-in per-test CPU accounting, to balance the suite's lanes with numbers.

``NBVS_TEST_CPU=FILE scripts/test ...`` appends one JSON line per test phase to FILE: the
test id, the phase (setup, call, teardown), when it started, whether it raised (a failure
or an error), its wall time and the CPU seconds it cost this
process (user + system) and the child processes reaped meanwhile (``RUSAGE_CHILDREN``: the
node processes and commands a test starts and waits for).  ``scripts/cpu_table.py FILE``
sums them per module.  Off (no hook work) without the variable.
"""

from __future__ import annotations

import json
import os
import resource
import time
from collections.abc import Generator, Iterator

import pluggy
import pytest

VAR = "NBVS_TEST_CPU"


def _cpu() -> tuple[float, float]:
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime, kids.ru_utime + kids.ru_stime


def _failed(
    item: pytest.Item, excinfo: tuple[type[BaseException], BaseException, object] | None
) -> bool:
    """Whether a phase ended in a failure or an error: a skip raises too, and so does a
    test marked xfail (its failure is the expected outcome)."""
    if excinfo is None or item.get_closest_marker("xfail") is not None:
        return False
    return not issubclass(excinfo[0], (pytest.skip.Exception, pytest.xfail.Exception))


def _phase(item: pytest.Item, phase: str) -> Generator[None, pluggy.Result[None], None]:
    path = os.environ.get(VAR)
    if not path:
        yield
        return
    start, wall0, (me0, kids0) = time.time(), time.monotonic(), _cpu()
    outcome = yield
    me1, kids1 = _cpu()
    line = {
        "test": item.nodeid,
        "phase": phase,
        "worker": os.environ.get("PYTEST_XDIST_WORKER", "main"),
        "start_unix_s": round(start, 3),
        "raised": _failed(item, outcome.excinfo),
        "wall_s": round(time.monotonic() - wall0, 3),
        "cpu_self_s": round(me1 - me0, 3),
        "cpu_children_s": round(kids1 - kids0, 3),
    }
    with open(path, "a") as fh:
        fh.write(json.dumps(line) + "\n")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_setup(item: pytest.Item) -> Iterator[None]:
    yield from _phase(item, "setup")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item: pytest.Item) -> Iterator[None]:
    yield from _phase(item, "call")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_teardown(item: pytest.Item) -> Iterator[None]:
    yield from _phase(item, "teardown")
