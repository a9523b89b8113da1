"""The test runner itself: the two xdist lanes (graph tests on one worker, costliest groups
first) and the fault ledger summed over the workers.

A real ``pytest -n N --dist loadgroup`` runs in a scratch directory whose conftest loads
``tests/conftest.py`` as a plugin.  Truths: the counts written into the scratch test files
by hand (which pass, which fail, of which kind) and the worker each test saw itself run on
(``PYTEST_XDIST_WORKER``), not the ledger's own bookkeeping.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from tests.conftest import REPO

pytest.importorskip("xdist")

_CONFTEST = 'pytest_plugins = ["tests.conftest"]\n'

_INI = """\
[pytest]
markers =
    slow: slow test
    ros: graph test
    daq: graph test
    late_lane: second graph lane
    fault: injects a fault
"""

#: Each test notes the worker it ran on: ``<name> <worker>`` lines in $LANES_LOG/<name>.
_WHERE = """\
import os
from pathlib import Path

import pytest


def note(name):
    log = Path(os.environ["LANES_LOG"])
    (log / name).write_text(os.environ.get("PYTEST_XDIST_WORKER", "none"))
    with open(log / "order", "a") as fh:
        fh.write(name + "\\n")
"""

_FILES = {
    # three faults of kind "alpha" through the ledger fixture: two clean, one not clean
    "test_fault_alpha.py": """
        pytestmark = pytest.mark.fault

        @pytest.mark.parametrize("k", [0, 1])
        def test_clean(fault_ledger, k):
            note(f"alpha_clean{k}")
            with fault_ledger.inject("alpha", "clean") as box:
                box["bytes_lost"] = 10

        def test_not_clean(fault_ledger):
            note("alpha_not_clean")
            with fault_ledger.inject("alpha", "broken"):
                assert 1 == 2
        """,
    # two faults counted by the report hook, of the module's kind "fault_beta": both clean
    "test_fault_beta.py": """
        pytestmark = pytest.mark.fault

        def test_one():
            note("beta_one")

        def test_two():
            note("beta_two")
        """,
    # graph tests in two modules, and a user of a session-scoped fixture of the suite
    "test_graph_a.py": """
        pytestmark = [pytest.mark.ros, pytest.mark.slow]

        def test_a():
            note("graph_a")
        """,
    "test_graph_b.py": """
        @pytest.mark.daq
        def test_b():
            note("graph_b")

        def test_session_user(shared):
            note("graph_session_user")
        """,
    # the late graph lane: its graph tests, and a session-fixture user that stays in the graph
    # group (the fixture is built once per worker)
    "test_graph_late.py": """
        pytestmark = [pytest.mark.late_lane, pytest.mark.ros]

        def test_late_one():
            note("late_one")

        def test_late_two():
            note("late_two")

        def test_late_session_user(shared):
            note("late_session_user")
        """,
    "test_plain.py": """
        def test_plain():
            note("plain")
        """,
    # a slow module that is not a graph module (as the colcon build is)
    "test_plain_slow.py": """
        @pytest.mark.slow
        def test_plain_slow():
            note("plain_slow")
        """,
}

_SESSION_FIXTURE = """
@pytest.fixture(scope="session")
def shared():
    return 1
"""


def _scratch_suite(root: Path) -> Path:
    """The scratch suite in ``root``: a conftest loading the suite's (and defining a session
    fixture, as the suite's own are), the test files, and the note helper."""
    root.mkdir(parents=True)
    (root / "conftest.py").write_text(_CONFTEST + "import pytest\n" + _SESSION_FIXTURE)
    (root / "pytest.ini").write_text(_INI)
    (root / "lanes_where.py").write_text(_WHERE)
    header = "import pytest\n\nfrom lanes_where import note\n"
    for name, body in _FILES.items():
        (root / name).write_text(header + textwrap.dedent(body))
    return root


def _env(**extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("NBVS_TEST_CPU", None)  # a profiled outer run must not get the scratch lines
    env.update(extra)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    return env


def _pytest(root: Path, *args: str, env: dict[str, str], timeout_s: float):
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-q", *args]
        + ["--rootdir", str(root), "-c", str(root / "pytest.ini"), str(root)],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


LANES = ("-n", "2", "--dist", "loadgroup", "--no-loadscope-reorder")  # as scripts/test


def test_lanes_group_tests_and_sum_the_fault_ledger(tmp_path: Path) -> None:
    root = _scratch_suite(tmp_path / "suite")
    log = tmp_path / "log"
    log.mkdir()
    report = tmp_path / "faults.json"
    env = _env(LANES_LOG=str(log), NBVS_FAULT_REPORT=str(report))
    out = _pytest(root, *LANES, env=env, timeout_s=300)
    text = out.stdout + out.stderr
    assert out.returncode == 1, text[-4000:]  # exactly the one deliberate failure
    assert "1 failed, 12 passed" in text, text[-4000:]

    where = {p.name: p.read_text() for p in log.iterdir() if p.name != "order"}
    assert len(where) == 13, where
    assert set(where.values()) == {"gw0", "gw1"}, where  # both lanes ran tests
    graph = {where[n] for n in ("graph_a", "graph_b", "graph_session_user", "late_session_user")}
    assert len(graph) == 1, where  # every graph test of the graph group on one worker
    assert where["late_one"] == where["late_two"], where  # the late group stays together
    alpha = {where[n] for n in ("alpha_clean0", "alpha_clean1", "alpha_not_clean")}
    assert len(alpha) == 1, where  # a module's tests stay together
    assert where["beta_one"] == where["beta_two"], where

    s = json.loads(report.read_text())
    assert s["faults_injected"] == 5, s
    assert s["by_kind"] == {"alpha": 3, "fault_beta": 2}, s
    assert s["failed_cleanly"] == 4, s
    assert s["bytes_lost"] == 20, s
    assert s["orphans_left"] == 0, s
    assert len(s["not_clean"]) == 1 and s["not_clean"][0].startswith("alpha: broken"), s
    assert "faults injected: 5 (alpha 3, fault_beta 2); failed cleanly: 4" in text, text[-3000:]


def test_fault_ledger_sums_two_workers_that_each_ran_one_fault_module(tmp_path: Path) -> None:
    """Only the two fault modules, two workers: one module each (two groups, two workers,
    so the first hand-out gives each one), and the controller's totals are their sum."""
    root = _scratch_suite(tmp_path / "suite")
    for name in _FILES:
        if not name.startswith("test_fault_"):
            (root / name).unlink()
    log = tmp_path / "log"
    log.mkdir()
    report = tmp_path / "faults.json"
    env = _env(LANES_LOG=str(log), NBVS_FAULT_REPORT=str(report))
    out = _pytest(root, "-n", "2", "--dist", "loadgroup", env=env, timeout_s=300)
    text = out.stdout + out.stderr
    assert out.returncode == 1, text[-4000:]
    where = {p.name: p.read_text() for p in log.iterdir()}
    alpha = {where[n] for n in ("alpha_clean0", "alpha_clean1", "alpha_not_clean")}
    beta = {where["beta_one"], where["beta_two"]}
    assert len(alpha) == 1 and len(beta) == 1 and alpha != beta, where
    s = json.loads(report.read_text())
    assert (s["faults_injected"], s["failed_cleanly"], s["bytes_lost"]) == (5, 4, 20), s


def test_groups_are_handed_out_costliest_first(tmp_path: Path) -> None:
    """One worker runs the groups in the order they are handed out: the graph group first
    (its tests in file order), then the modules with a slow test, then the rest in file
    order, the late graph group last.  Truth: the order the tests noted themselves running
    in."""
    root = _scratch_suite(tmp_path / "suite")
    log = tmp_path / "log"
    log.mkdir()
    out = _pytest(root, *LANES[:1], "1", *LANES[2:], env=_env(LANES_LOG=str(log)), timeout_s=300)
    assert out.returncode == 1, (out.stdout + out.stderr)[-4000:]
    order = (log / "order").read_text().split()
    assert order == [
        "graph_a",
        "graph_b",
        "graph_session_user",
        "late_session_user",
        "plain_slow",
        "alpha_clean0",
        "alpha_clean1",
        "alpha_not_clean",
        "beta_one",
        "beta_two",
        "plain",
        "late_one",
        "late_two",
    ], order


def test_without_loadgroup_no_group_is_added(tmp_path: Path) -> None:
    """A developer's plain run (no xdist) keeps the node ids as they are."""
    root = _scratch_suite(tmp_path / "suite")
    out = _pytest(root, "--collect-only", env=_env(LANES_LOG=str(tmp_path)), timeout_s=120)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    ids = [line for line in out.stdout.splitlines() if "::" in line]
    assert "test_graph_a.py::test_a" in ids, out.stdout
    assert len(ids) == 13 and not any("@" in i for i in ids), ids


def test_cpu_profile_writes_a_line_per_phase_and_marks_the_failure(tmp_path: Path) -> None:
    """``NBVS_TEST_CPU=FILE``: three phases for each of the scratch suite's 13 tests and the
    skip and the xfail added here, only the one deliberate failure marked as raised (in its
    call), and ``scripts/cpu_table.py`` sums it."""
    root = _scratch_suite(tmp_path / "suite")
    (root / "test_skips.py").write_text(
        "import pytest\n\n\ndef test_skipped():\n    pytest.skip('not here')\n\n\n"
        "@pytest.mark.xfail(strict=True)\ndef test_xfailed():\n    assert False\n"
    )
    log = tmp_path / "log"
    log.mkdir()
    prof = tmp_path / "cpu.jsonl"
    out = _pytest(
        root, *LANES, env=_env(LANES_LOG=str(log), NBVS_TEST_CPU=str(prof)), timeout_s=300
    )
    assert out.returncode == 1, (out.stdout + out.stderr)[-4000:]
    lines = [json.loads(ln) for ln in prof.read_text().splitlines()]
    assert len(lines) == 15 * 3, len(lines)
    assert {ln["phase"] for ln in lines} == {"setup", "call", "teardown"}
    raised = [(ln["test"].split("::")[-1], ln["phase"]) for ln in lines if ln["raised"]]
    assert raised == [("test_not_clean", "call")], raised
    assert {ln["worker"] for ln in lines} == {"gw0", "gw1"}
    table = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "cpu_table.py"), str(prof)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert table.returncode == 0, table.stderr
    assert "test_fault_alpha.py" in table.stdout, table.stdout
