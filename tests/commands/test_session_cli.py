"""``nbvs demo`` / ``nbvs measure`` as real processes: failures, signals, orphans.

A failed session still writes its ``--json`` (``"ok": false`` and the error) and its bag ends
with the ``end`` event carrying the error; a killed node is named; SIGKILL of the launcher
leaves no process of its graph behind.  (``nbvs measure`` against ``nbvs launch`` with a
killed node: the kill matrix, ``tests/nodes/test_node_failures.py``.)  Sessions whose test
asserts no fit number run the short trajectory (``SHORT_TRAJECTORY`` of
tests/helpers/session_fixtures.py); the successful demo's JSON and bag are the shared
``demo_run``'s.
"""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest

from tests.commands.cli_procs import (
    Cli,
    cli_env,
    domain_of,
    domain_pids,
    kill_domain,
    node_pid,
    session_events,
    survivors,
)
from tests.conftest import LEDGER
from tests.helpers.session_fixtures import SHORT_TRAJECTORY, run_cli

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.fault]

FIRST_ITERATION = r"iteration 1: AC part E2"


def _json(path: Path) -> dict:
    assert path.is_file(), f"{path} was not written"
    return json.loads(path.read_text())


def test_demo_with_a_killed_node_writes_failed_json_and_end_event(tmp_path: Path) -> None:
    out = tmp_path / "out.json"
    demo = Cli(
        ["demo", "--json", str(out), "--no-report", "--session-id", "killed", *SHORT_TRAJECTORY],
        tmp_path,
    )
    dom = None
    try:
        dom = domain_of(demo)
        demo.wait_for(FIRST_ITERATION, 120)
        os.kill(node_pid(dom, "miic_learner"), signal.SIGKILL)
        rc = demo.wait(60)
        assert rc == 1, demo.output()
        assert "Traceback" not in demo.stderr(), demo.output()
        result = _json(out)
        assert result["ok"] is False
        assert result["session_id"] == "killed"
        assert "miic_learner" in result["error"]
        bag = Path(result["bag"])
        events = session_events(bag)
        assert events and events[0]["event"] == "start"
        assert events[-1]["event"] == "end", events
        assert "miic_learner" in events[-1]["summary"]["error"]
        assert events[-1]["summary"]["ok"] is False
    finally:
        demo.close()
        if dom is not None:
            kill_domain(dom)


def test_demo_refused_by_the_plant_writes_failed_json(tmp_path: Path) -> None:
    """A sim_plant.yaml the plant refuses: the plant dies at start, no bag, JSON says why."""
    from nbvs_ros.launch import default_config_dir

    cdir = tmp_path / "config"
    cdir.mkdir()
    for f in default_config_dir().glob("*.yaml"):
        (cdir / f.name).write_text(f.read_text())
    text = (cdir / "sim_plant.yaml").read_text()
    (cdir / "sim_plant.yaml").write_text(
        text.replace("initial_surface: soft", "initial_surface: rubber")
    )
    out = tmp_path / "out.json"
    demo = run_cli(
        ["demo", "--json", str(out), "--no-report", "--config-dir", str(cdir), "--session-id", "r"],
        tmp_path,
    )
    assert demo.code == 1, demo.output()
    result = _json(out)
    assert result["ok"] is False and result["session_id"] == "r"
    assert "sim_plant" in result["error"], result
    assert not result.get("bag")


def test_successful_demo_json_says_ok(demo_run) -> None:
    _work, result, bag, _report = demo_run
    assert result["ok"] is True and "error" not in result
    events = session_events(bag)
    assert events[-1]["event"] == "end" and events[-1]["summary"]["ok"] is True


def test_sigint_during_report_one_line_json_written(tmp_path: Path) -> None:
    out = tmp_path / "out.json"
    demo = Cli(["demo", "--json", str(out), "--iterations", "1"], tmp_path)
    try:
        demo.wait_for(r"\nsession \S+ done in", 180)
        time.sleep(0.3)  # inside the report step (it takes seconds)
        demo.popen.send_signal(signal.SIGINT)
        rc = demo.wait(60)
        assert rc == 130, demo.output()
        assert "Traceback" not in demo.stderr(), demo.output()
        assert "interrupted" in demo.stderr()
        result = _json(out)
        assert result["ok"] is True and result.get("bag")
    finally:
        demo.close()


def test_sigkill_of_demo_leaves_no_orphans(tmp_path: Path) -> None:
    """SIGKILL ``nbvs demo`` mid-session, three times: nothing of its domain survives 10 s."""
    orphans: list[dict[int, str]] = []
    for trial in range(3):
        work = tmp_path / f"t{trial}"
        work.mkdir()
        demo = Cli(["demo", "--no-report", "--session-id", f"k{trial}", *SHORT_TRAJECTORY], work)
        dom = None
        try:
            dom = domain_of(demo)
            demo.wait_for(FIRST_ITERATION, 120)
            assert len(domain_pids(dom)) >= 7, domain_pids(dom)
            demo.popen.kill()
            demo.wait(10)
            # 10 s: the driver's shutdown ramp waits <= 2 x 1 s for a rig that is dying too.
            orphans.append(survivors(dom, 10.0))
        finally:
            demo.close()
            if dom is not None:
                kill_domain(dom)
    counts = [len(o) for o in orphans]
    print(f"orphans per trial after SIGKILL of nbvs demo: {counts}")
    LEDGER.orphans += sum(counts)  # the demo's own domains: the fixture cannot see them
    assert counts == [0, 0, 0], orphans


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_while_measure_waits_for_the_graph(
    tmp_path: Path, domain_id: int, sig: signal.Signals
) -> None:
    """Ctrl-C (or SIGTERM) while ``measure`` waits for a graph: one line, 130, JSON written,
    and a clean exit (no abort from a spin thread alive at exit)."""
    out = tmp_path / "out.json"
    env = cli_env(ROS_DOMAIN_ID=str(domain_id))
    measure = Cli(["measure", "--json", str(out), "--session-id", "w"], tmp_path, env)
    try:
        measure.wait_for(r"nbvs measure: session w", 60)
        time.sleep(2.0)
        measure.popen.send_signal(sig)
        rc = measure.wait(15)
        assert rc == 130, measure.output()
        err = measure.stderr()
        assert "Traceback" not in err and "terminate called" not in err, err
        assert [ln for ln in err.splitlines() if ln.startswith("error:")] == [
            "error: interrupted; the session's goals were cancelled"
        ], err
        result = _json(out)
        assert result == {**result, "ok": False, "session_id": "w", "error": "interrupted"}
    finally:
        measure.close()


def test_sigkill_of_demo_during_start_up_leaves_no_orphans(tmp_path: Path) -> None:
    """SIGKILL ``nbvs demo`` right after it spawned its nodes (before they could ask the
    kernel for a parent-death signal): each node sees it was orphaned and exits."""
    counts = []
    for trial in range(2):
        work = tmp_path / f"t{trial}"
        work.mkdir()
        demo = Cli(["demo", "--no-report"], work)
        dom = None
        try:
            dom = domain_of(demo)
            deadline = time.monotonic() + 10
            while len(domain_pids(dom)) < 7 and time.monotonic() < deadline:
                time.sleep(0.02)
            demo.popen.kill()
            demo.wait(10)
            left = survivors(dom, 15.0)
            counts.append(len(left))
        finally:
            demo.close()
            if dom is not None:
                kill_domain(dom)
    print(f"orphans per trial after SIGKILL of nbvs demo during start-up: {counts}")
    LEDGER.orphans += sum(counts)
    assert counts == [0, 0]
