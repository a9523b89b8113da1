"""Shared runs of the ``nbvs`` session commands, for the tests that only read their outputs.

Each fixture runs its commands once per test session, in this process (``cli.main``) where
no separate process is the point, each in its own scratch directory and on its own DDS
domain (``nbvs demo`` / ``nbvs map`` lease one themselves; the launched graph gets a lease
here), and returns what the commands wrote: session JSON, bags, reports, captured output.
Registered in tests/conftest.py (``pytest_plugins``).

* ``demo_run``: one default ``nbvs demo`` (the paper's settings) with its report.
* ``small_map``: one small two-material ``nbvs map`` with ``--approach``, killed after two
  points and resumed (see :data:`MAP_GRID`).
* ``miscal_launch``: ``nbvs launch --sim --rig-file config/rigs/miscalibrated_rig.yaml`` and,
  on that one graph, a refused ``measure``, ``measure --calibrate``, ``calibrate --running
  --apply`` and a ``measure --calibrate`` whose learner is killed.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import subprocess
import time
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from nbvs_ros import cli
from nbvs_ros.launch import default_config_dir
from nbvs_ros.procs import allocate_domain_id
from tests.commands.cli_procs import Cli, cli_env, domain_of, kill_domain, node_pid

REPO = Path(__file__).resolve().parents[2]
MISCALIBRATED_RIG = default_config_dir() / "rigs" / "miscalibrated_rig.yaml"
TWO_MATERIALS = REPO / "config" / "samples" / "two_materials.yaml"

#: A short trajectory for demos whose test asserts no fit number (faults, refusals,
#: plumbing): 1 s with a 3 kHz band at the rig's 50 kHz (50 000 samples instead of the
#: paper's 300 000).  A lower rate is not used: a demo with ``--sample-rate 10000`` failed
#: its first run (the simulated plant acknowledged none of its 5000-sample blocks within the
#: driver's ack_timeout_s, 5 s; seen once at load ~29, not investigated further).
SHORT_TRAJECTORY = ["--duration", "1", "--cutoff", "3000"]
#: The same for ``nbvs measure`` on a running graph, which must keep the rig's sample rate and
#: the estimator's band: 1 s instead of 6 s.
SHORT_MEASURE = ["--duration", "1"]

#: A short map session: 2 s at a 3 kHz band (the default 4.5 kHz band needs a longer record);
#: learning stops at 2.5 % AC-part E2 (a cold start needs 3 iterations for it, seen 2.0 %
#: at the third; the neighbour's input reaches it at once, seen 1.4 %), so the iteration
#: counts compare the starts rather than the stall rule's reading of noise.
MAP_FAST = ["--duration", "2", "--cutoff", "3000", "--iterations", "4", "--target-e2", "2.5"]
#: The smallest grid with both materials and a warm-started neighbour of the same material:
#: x = -2, -1, 0 um (serpentine order p000, p001, p002): matrix (cold start), matrix (warm
#: from p000) and the inclusion (the circle of radius 0.6 um at the origin).
MAP_GRID = ["--grid", "3x1", "--step", "1e-6", "--origin=-1e-6,0"]
#: A rig whose tip starts 1 um above the surface: ``--approach`` must find it at each point.
GAP_RIG = "name: tip 1 um above\napproach:\n  start_gap_m: 1.0e-6\n"


@dataclass
class CliRun:
    """One ``nbvs`` command run in this process: exit status and what it printed."""

    code: int
    out: str
    err: str
    cwd: Path
    files: dict[str, Path] = field(default_factory=dict)

    def output(self) -> str:
        """The tails of stdout and stderr, for assertion messages."""
        return f"--- stdout\n{self.out[-3000:]}\n--- stderr\n{self.err[-3000:]}"

    def json(self, name: str) -> dict:
        """The JSON file ``name`` (relative to the run's directory) the command wrote."""
        path = self.cwd / name
        assert path.is_file(), f"{path} was not written:\n{self.output()}"
        return json.loads(path.read_text())


@contextlib.contextmanager
def _environment(env: Mapping[str, str | None]) -> Iterator[None]:
    """``os.environ`` with ``env`` set (None: unset) meanwhile; restored afterwards."""
    old = {k: os.environ.get(k) for k in env}
    try:
        for k, v in env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_cli(argv: list[str], cwd: Path, env: Mapping[str, str | None] | None = None) -> CliRun:
    """``nbvs ARGV`` in this process (``cli.main``) in ``cwd``, stdout/stderr captured.

    ``env``: variables set (None: unset) while it runs, e.g. ``ROS_DOMAIN_ID`` for
    ``measure``.  The session commands turn SIGINT/SIGTERM/SIGHUP into KeyboardInterrupt
    (``procs.interrupt_on_termination``): the handlers, the working directory and the
    environment are restored afterwards.  An argparse refusal (SystemExit) is its code.
    """
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    out, err = io.StringIO(), io.StringIO()
    here = Path.cwd()
    env = {"ROS_DOMAIN_ID": None, **(env or {})}
    try:
        os.chdir(cwd)
        with (
            _environment(env),
            contextlib.redirect_stdout(out),
            contextlib.redirect_stderr(err),
        ):
            try:
                code = cli.main(argv)
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else 1
    finally:
        os.chdir(here)
        for s, h in handlers.items():
            signal.signal(s, h)
    return CliRun(code, out.getvalue(), err.getvalue(), cwd)


#: Warning categories a plain ``python`` process does not print (its default filters).
_SILENT_WARNINGS = (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning)


def run_nbvs(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """``nbvs ARGV`` in this process, as a CompletedProcess (returncode, stdout, stderr).

    Python warnings the command raises are appended to stderr as a separate process would
    print them (``RuntimeWarning: ...``; not the categories a plain process hides), so a
    test that checks stderr for "Warning" still sees them although pytest captures them.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run = run_cli(argv, cwd)
    shown = [w for w in caught if not issubclass(w.category, _SILENT_WARNINGS)]
    err = run.err + "".join(f"{w.category.__name__}: {w.message}\n" for w in shown)
    return subprocess.CompletedProcess(["nbvs", *argv], run.code, run.out, err)


def run_cli_capsys(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """``nbvs ARGV`` in this process with the test's capsys: (exit status, stdout, stderr).

    For the quick refusals (parse errors, bad input): the caller chdirs (monkeypatch) to
    where the command may write.  Signal handlers a command installs are restored.
    """
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    capsys.readouterr()
    try:
        try:
            code = cli.main(argv)
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
    finally:
        for s, h in handlers.items():
            signal.signal(s, h)
    got = capsys.readouterr()
    return code, got.out, got.err


# ------------------------------------------------------------------------------ the demo


@pytest.fixture(scope="session")
def demo_run(tmp_path_factory) -> tuple[Path, dict, Path, Path]:
    """One default ``nbvs demo`` in a scratch directory: (work dir, session JSON, bag dir,
    report)."""
    work = tmp_path_factory.mktemp("demo")
    run = run_cli(["demo", "--json", str(work / "session.json")], work)
    assert run.code == 0, run.output()
    result = run.json("session.json")
    return work, result, Path(result["bag"]), work / result["report"]


# ------------------------------------------------------------------------------- the map


@pytest.fixture(scope="session")
def small_map(tmp_path_factory) -> dict:
    """``nbvs map`` of :data:`MAP_GRID` on config/samples/two_materials.yaml with the tip
    1 um above the surface and ``--approach``, killed (SIGKILL, a separate process) once
    p001 is done and resumed (in this process).

    Returns {"root", "killed": Cli, "before": index after the kill, "mtimes": done point ->
    metadata.yaml mtime after the kill, "resumed": CliRun, "index": the final index}.
    """
    root = tmp_path_factory.mktemp("map")
    rig = root / "gap.yaml"
    rig.write_text(GAP_RIG)
    args = ["map", *MAP_GRID, "--sample", str(TWO_MATERIALS), "--map-id", "m3"]
    args += ["--rig-file", str(rig), "--approach", *MAP_FAST]
    killed = Cli(args, root, tag="killed")
    try:
        killed.wait_for(r"point p001 done", 400)
        killed.popen.send_signal(signal.SIGKILL)
        killed.wait(30)
    finally:
        killed.close()
    # the launcher died with SIGKILL: its node processes are orphans; stop them
    with contextlib.suppress(AssertionError):
        kill_domain(domain_of(killed, 5))
    before = json.loads((root / "bags" / "m3" / "map_index.json").read_text())
    mtimes = {
        p["point"]: (Path(p["bag"]) / "metadata.yaml").stat().st_mtime_ns
        for p in before["points"]
        if p["status"] == "done"
    }
    resumed = run_cli(["map", "--resume", "m3", "--json", "map.json"], root)
    index = json.loads((root / "bags" / "m3" / "map_index.json").read_text())
    return {
        "root": root,
        "killed": killed,
        "before": before,
        "mtimes": mtimes,
        "resumed": resumed,
        "index": index,
    }


# ------------------------------------------------------------- the miscalibrated rig graph


@pytest.fixture(scope="session")
def miscal_launch(tmp_path_factory) -> dict:
    """``nbvs launch --sim --rig-file config/rigs/miscalibrated_rig.yaml`` (a process) and
    four clients on that one graph, in this order:

    1. ``refused``: ``measure --sample-rate 100000`` (the rig runs at 50 kHz): refused;
    2. ``measure``: ``measure --calibrate --iterations 4`` from the lab's believed (wrong)
       lever values;
    3. ``calibrate``: ``calibrate --running --apply``;
    4. ``killed``: ``measure --calibrate`` (a process, short trajectory) whose miic_learner
       is killed at its first iteration; ``nbvs launch`` then stops the graph.

    Returns {"work", "domain", "refused", "measure", "calibrate": CliRun, "killed": Cli,
    "killed_rc", "killed_exit_s" (from the kill to the client's exit), "launch_log": the
    launcher's output}.
    """
    work = tmp_path_factory.mktemp("miscal")
    with allocate_domain_id() as lease:
        dom = lease.domain_id
        env = cli_env(ROS_DOMAIN_ID=str(dom))
        on_graph = {"ROS_DOMAIN_ID": str(dom)}
        launch = Cli(
            ["launch", "--sim", "--rig-file", str(MISCALIBRATED_RIG), "--domain-id", str(dom)],
            work,
            env,
            "launch",
        )
        out: dict = {"work": work, "domain": dom}
        try:
            for node in ("probe_controller", "miic_learner", "compliance_estimator", "xy_stage"):
                node_pid(dom, node, 60)
            refused = ["measure", "--sample-rate", "100000", "--cutoff", "4500", "--no-record"]
            out["refused"] = run_cli([*refused, "--no-report", "--json", "m.json"], work, on_graph)
            # 4 MIIC iterations, not the default 6: E0 is checked to 2 %, and the 5th and 6th
            # iterations only refine a tracking error already below 1 % AC-part E2 (seen
            # 126, 16, 2.8, 0.98, 0.92, 0.91 %)
            measure = ["measure", "--calibrate", "--iterations", "4", "--no-report"]
            out["measure"] = run_cli(
                [*measure, "--json", "s.json", "--session-id", "mc"], work, on_graph
            )
            out["calibrate"] = run_cli(
                ["calibrate", "--running", "--apply", "--json", "cal.json"], work, on_graph
            )
            killed = Cli(
                ["measure", "--calibrate", "--json", "k.json", "--no-report", "--session-id", "k"]
                + SHORT_MEASURE,
                work,
                env,
                "killed",
            )
            out["killed"] = killed
            try:
                killed.wait_for(r"iteration 1:", 240)
                os.kill(node_pid(dom, "miic_learner"), signal.SIGKILL)
                t_kill = time.monotonic()
                out["killed_rc"] = killed.wait(90)
                out["killed_exit_s"] = time.monotonic() - t_kill
            finally:
                killed.close()
            launch.wait(60)
            out["launch_log"] = launch.stdout() + launch.stderr()
        finally:
            launch.close()
            kill_domain(dom)
    return out
