"""Shared fixtures: every ROS test gets its own DDS domain, context and executor thread."""

from __future__ import annotations

import contextlib
import inspect
import os
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

# Discovery stays on this host for everything the tests start (in-process and children).
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from nbvs_ros.procs import ProcessGroup, allocate_domain_id, ros_env  # noqa: E402
from tests.helpers.procscan import processes_with_env  # noqa: E402

pytest_plugins = ["tests.helpers.session_fixtures", "tests.helpers.cpu_profile"]


@pytest.fixture
def domain_id() -> Iterator[int]:
    """A DDS domain id no other test or test run on this machine is using."""
    with allocate_domain_id() as lease:
        yield lease.domain_id


@pytest.fixture
def ros_context(domain_id: int):
    """An initialised ``rclpy.Context`` on the test's own domain; shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        yield ctx
    finally:
        if ctx.ok():
            rclpy.shutdown(context=ctx)


@pytest.fixture
def executor(ros_context):
    """A MultiThreadedExecutor spinning in a background thread; nodes added by the test."""
    from rclpy.executors import MultiThreadedExecutor

    ex = MultiThreadedExecutor(num_threads=4, context=ros_context)
    thread = threading.Thread(target=ex.spin, daemon=True, name="test-executor")
    thread.start()
    try:
        yield ex
    finally:
        for node in list(ex.get_nodes()):
            ex.remove_node(node)
            node.destroy_node()
        ex.shutdown(timeout_sec=2.0)
        thread.join(timeout=5.0)


@pytest.fixture
def processes(domain_id: int) -> Iterator[ProcessGroup]:
    """Start child processes on the test's domain; all are reaped when the test ends."""
    group = ProcessGroup(env=ros_env(domain_id))
    try:
        yield group
    finally:
        group.stop()


# ----------------------------------------------------------------------- fault injection
# Tests marked `fault` inject a fault (a kill, SIGSTOP, a concurrent session, a hostile
# request, a crafted bag, a full disk) and record what happened in the session-wide ledger;
# the totals are printed at the end of the run (and written to $NBVS_FAULT_REPORT as JSON).


class FaultLedger:
    """Counts of the fault-injection tests: faults, clean failures, bytes lost, orphans."""

    def __init__(self) -> None:
        self.faults: dict[str, int] = {}
        self.failed_cleanly = 0
        self.not_clean: list[str] = []
        self.bytes_lost = 0
        self.orphans = 0

    def record(self, kind: str, *, clean: bool, bytes_lost: int = 0, what: str = "") -> None:
        """One injected fault of ``kind``; ``clean``: the system failed (or refused) cleanly."""
        self.faults[kind] = self.faults.get(kind, 0) + 1
        if clean:
            self.failed_cleanly += 1
        else:
            self.not_clean.append(f"{kind}: {what}")
        self.bytes_lost += int(bytes_lost)

    @contextlib.contextmanager
    def inject(self, kind: str, what: str = "") -> Iterator[dict]:
        """Record one fault around the test's checks: clean if they all pass.

        ``box["bytes_lost"]`` may be set by the test (e.g. what a crash cost a bag)."""
        box = {"bytes_lost": 0}
        try:
            yield box
        except BaseException as exc:
            self.record(
                kind, clean=False, bytes_lost=box["bytes_lost"], what=f"{what} {exc!r}"[:200]
            )
            raise
        self.record(kind, clean=True, bytes_lost=box["bytes_lost"])

    def merge(self, other: dict) -> None:
        """Add the ``summary()`` of another process's ledger (an xdist worker's) to this one."""
        for kind, n in other["by_kind"].items():
            self.faults[kind] = self.faults.get(kind, 0) + int(n)
        self.failed_cleanly += int(other["failed_cleanly"])
        self.not_clean.extend(other["not_clean"])
        self.bytes_lost += int(other["bytes_lost"])
        self.orphans += int(other["orphans_left"])

    def summary(self) -> dict:
        return {
            "faults_injected": sum(self.faults.values()),
            "by_kind": dict(sorted(self.faults.items())),
            "failed_cleanly": self.failed_cleanly,
            "not_clean": self.not_clean,
            "bytes_lost": self.bytes_lost,
            "orphans_left": self.orphans,
        }


LEDGER = FaultLedger()


@pytest.fixture
def fault_ledger() -> FaultLedger:
    return LEDGER


def processes_on_domain(domain: int) -> list[int]:
    """PIDs (other than this one) whose environment has ROS_DOMAIN_ID=<domain>."""
    return list(processes_with_env("ROS_DOMAIN_ID", str(domain)))


@pytest.fixture(autouse=True)
def _no_orphans_after_faults(request):
    """After a `fault` test: no process of its DDS domain may survive it (checked, counted)."""
    watch = request.node.get_closest_marker("fault") is not None and (
        "domain_id" in request.fixturenames
    )
    # Asked for here, the domain lease outlives this fixture's teardown below.
    domain = request.getfixturevalue("domain_id") if watch else None
    yield
    if domain is None:
        return
    import signal
    import time

    deadline = time.monotonic() + 10.0
    left = processes_on_domain(domain)
    while left and time.monotonic() < deadline:
        time.sleep(0.2)
        left = processes_on_domain(domain)
    for pid in left:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    LEDGER.orphans += len(left)
    assert not left, f"{len(left)} orphan process(es) on domain {domain}: {left}"


#: Key of a worker's ledger in ``config.workeroutput`` (pytest-xdist hands it to the controller).
LEDGER_KEY = "nbvs_fault_ledger"


def pytest_sessionfinish(session: pytest.Session) -> None:
    """In an xdist worker: hand this worker's ledger to the controller, which sums them."""
    out = getattr(session.config, "workeroutput", None)
    if out is not None:
        out[LEDGER_KEY] = LEDGER.summary()


@pytest.hookimpl(optionalhook=True)  # a pytest-xdist hook: absent without the plugin
def pytest_testnodedown(node, error) -> None:
    """In the xdist controller: add the ledger of a worker that finished."""
    summary = getattr(node, "workeroutput", {}).get(LEDGER_KEY)
    if summary is not None:
        LEDGER.merge(summary)


def pytest_terminal_summary(terminalreporter, config: pytest.Config) -> None:
    """The fault-injection totals of the run (all workers'): one line, and the JSON file."""
    if hasattr(config, "workerinput"):  # a worker: its ledger goes to the controller
        return
    s = LEDGER.summary()
    if not s["faults_injected"]:
        return
    import json

    terminalreporter.section("fault injection")
    kinds = ", ".join(f"{k} {v}" for k, v in s["by_kind"].items())
    terminalreporter.write_line(
        f"faults injected: {s['faults_injected']} ({kinds}); "
        f"failed cleanly: {s['failed_cleanly']}; bytes lost: {s['bytes_lost']}; "
        f"orphans left: {s['orphans_left']}"
    )
    for line in s["not_clean"]:
        terminalreporter.write_line(f"  not clean: {line}")
    out = os.environ.get("NBVS_FAULT_REPORT")
    if out:
        Path(out).write_text(json.dumps(s, indent=2) + "\n")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """A `fault` test that does not keep its own ledger entry counts as one fault of its
    module's kind (e.g. `integrity`, `recover_safety`), clean when it passed."""
    outcome = yield
    report = outcome.get_result()
    if report.when != "call" or item.get_closest_marker("fault") is None:
        return
    if "fault_ledger" in getattr(item, "fixturenames", ()):
        return
    kind = item.module.__name__.rsplit(".", 1)[-1].removeprefix("test_")
    LEDGER.record(kind, clean=report.passed, what=item.name)


#: Markers of the graph tests: node processes over DDS, CPU-heavy simulators.
GRAPH_MARKERS = ("ros", "daq")
#: The xdist group of every graph test and every user of a session-scoped fixture of ours
#: (a whole ``nbvs demo`` shared by its readers): one worker runs them one after another.
GRAPH_GROUP = "graph"
#: The second graph lane: graph modules marked ``late_lane`` (DAQ and stage tests, no session
#: fixture), handed out last, so the worker that finishes the other modules first runs them
#: beside the tail of the graph lane.  One graph lane left that worker idle for the last
#: half of the run (fresh clone, NBVS_TEST_CPU: graph lane 1455 s of tests, the other 542 s).
LATE_GRAPH_GROUP = "graph-late"


def _uses_a_session_fixture_of_ours(item: pytest.Item) -> bool:
    """Whether ``item`` asks for a session-scoped fixture of this suite (e.g. ``demo_run``:
    a whole ``nbvs demo``), i.e. one defined in a file of the checkout, not of an installed
    plugin: built once per worker under xdist, so its users share one worker."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return False
    root, venv = item.config.rootpath.resolve(), Path(sys.prefix).resolve()
    for name in item.fixturenames:
        for fdef in info.name2fixturedefs.get(name, ()):
            if fdef.scope != "session":
                continue
            try:
                where = Path(inspect.getfile(fdef.func)).resolve()
            except TypeError:  # a builtin
                continue
            if where.is_relative_to(root) and not where.is_relative_to(venv):
                return True
    return False


def _module_of(item: pytest.Item) -> str:
    return item.nodeid.split("::", 1)[0]


def lane_of(item: pytest.Item) -> str:
    """The xdist group of ``item``: ``GRAPH_GROUP`` for a user of a session fixture of ours
    or a graph test (marker ``ros`` or ``daq``), ``LATE_GRAPH_GROUP`` for a graph test of a
    ``late_lane`` module, else its file (a module's fixtures are built once)."""
    if _uses_a_session_fixture_of_ours(item):
        return GRAPH_GROUP
    if any(item.get_closest_marker(m) is not None for m in GRAPH_MARKERS):
        return GRAPH_GROUP if item.get_closest_marker("late_lane") is None else LATE_GRAPH_GROUP
    return _module_of(item)


def hand_out_rank(lane: str, module: str, slow_modules: set[str]) -> int:
    """When a test of group ``lane`` in file ``module`` is handed out (``--no-loadscope-reorder``
    keeps the collection order): 0 the graph group (the longest), 1 a module with a ``slow``
    test (the colcon build is one), 2 the rest, 3 the late graph group, to whichever worker
    is free first."""
    if lane == GRAPH_GROUP:
        return 0
    if lane == LATE_GRAPH_GROUP:
        return 3
    return 1 if module in slow_modules else 2


# tryfirst: xdist's worker hook (registered after this conftest, so called before it) turns
# the ``xdist_group`` markers into node ids; the markers must be on the items by then.
@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Two lanes on two cores (``scripts/test``: ``-n 2 --dist loadgroup
    --no-loadscope-reorder``): the graph tests form one xdist group, which one worker runs
    serially, while the other worker runs the rest module by module, then the late graph
    group; groups are handed out costliest first (:func:`hand_out_rank`, a stable sort of
    the items), so no long module but the late graph group is left for the end.  All graph
    tests side by side
    (per-module groups, or three workers) were tried: the cores were then saturated, the
    same work took more CPU, the run was no faster and races surfaced.  Without ``--dist
    loadgroup`` (e.g. ``scripts/test tests/core``) nothing changes.  No test is rerun: a
    flaky test is a bug to fix at its cause."""
    if not getattr(config.option, "loadgroup", False):  # set in xdist workers only
        return
    slow = {_module_of(i) for i in items if i.get_closest_marker("slow") is not None}
    lanes = {i.nodeid: lane_of(i) for i in items}  # once per item: it walks the fixtures
    items.sort(key=lambda i: hand_out_rank(lanes[i.nodeid], _module_of(i), slow))
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(lanes[item.nodeid]))
