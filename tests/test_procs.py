"""Child processes and SIGINT: a parent that ignores SIGINT (a shell's background job, ``nohup``)
still starts children that stop on it.

Truths: the kernel's own view of each process (``SigIgn`` in ``/proc/<pid>/status``) and the
exit status a signal leaves (``-SIGINT`` for a program without a handler), not the code's.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from nbvs_ros.procs import with_default_sigint
from tests.conftest import REPO

PY = sys.executable


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _ignoring_sigint(script: str, timeout_s: float) -> dict:
    """Run ``script`` in a Python started the way a background job is: SIGINT inherited as
    ignored (``trap "" INT`` in the shell, then ``exec``); its last stdout line is JSON."""
    out = subprocess.run(
        ["bash", "-c", 'trap "" INT; exec "$@"', "bash", PY, "-c", script],
        env=_env(),
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


_GROUP = """
import json, os, signal, subprocess, time
from pathlib import Path
from nbvs_ros.procs import ProcessGroup, sigint_ignored

def ignores_sigint(pid):
    line = next(l for l in Path(f"/proc/{pid}/status").read_text().splitlines()
                if l.startswith("SigIgn:"))
    return bool(int(line.split()[1], 16) & (1 << (signal.SIGINT - 1)))

plain = subprocess.Popen(["sleep", "60"])
group = ProcessGroup()
child = group.start("sleeper", ["sleep", "60"])
# exec has happened once /proc shows the program's own name (the wrapper is a python)
for _ in range(500):
    if Path(f"/proc/{child.popen.pid}/comm").read_text().strip() == "sleep":
        break
    time.sleep(0.01)
found = {
    "parent_ignores": sigint_ignored() and ignores_sigint(os.getpid()),
    "plain_child_ignores": ignores_sigint(plain.pid),
    "group_child_ignores": ignores_sigint(child.popen.pid),
    "group_child_comm": Path(f"/proc/{child.popen.pid}/comm").read_text().strip(),
}
os.killpg(child.popen.pid, signal.SIGINT)  # SIGINT alone: no escalation here
try:
    found["group_child_status"] = child.popen.wait(timeout=20)
except subprocess.TimeoutExpired:
    found["group_child_status"] = "still running 20 s after SIGINT"
plain.kill()
plain.wait()
group.stop(grace_s=1.0)
print(json.dumps(found))
"""


def test_process_group_children_of_a_sigint_ignoring_parent_stop_on_sigint() -> None:
    """The launcher's children (``ProcessGroup``) start with SIGINT at its default although
    the launcher ignores it; a plain ``Popen`` child of the same parent ignores it (the
    inheritance this guards against), and the wrapper leaves the program itself running."""
    found = _ignoring_sigint(_GROUP, timeout_s=60)
    assert found["parent_ignores"] is True, found
    assert found["plain_child_ignores"] is True, found
    assert found["group_child_ignores"] is False, found
    assert found["group_child_comm"] == "sleep", found
    assert found["group_child_status"] == -2, found  # killed by SIGINT (signal 2)


def test_a_missing_program_is_reported_by_popen_as_usual() -> None:
    from nbvs_ros.procs import with_default_sigint

    argv = ["nbvs-no-such-program-anywhere", "--flag"]
    assert with_default_sigint(argv) == argv
    with pytest.raises(FileNotFoundError):
        subprocess.Popen(with_default_sigint(argv))


_SIM_DAQ = """
import json, signal, subprocess, sys, time
from nbvs_ros.procs import sigint_ignored, with_default_sigint

argv = [sys.executable, "-m", "nbvs_ros.cli", "sim-daq", "--port", "0"]
proc = subprocess.Popen(with_default_sigint(argv), stdout=subprocess.PIPE, text=True)
line = proc.stdout.readline()
t0 = time.monotonic()
proc.send_signal(signal.SIGINT)
try:
    status = proc.wait(timeout=30)
except subprocess.TimeoutExpired:
    proc.kill()
    status = "still running 30 s after SIGINT"
print(json.dumps({"parent_ignores": sigint_ignored(), "ready": line.strip(),
                  "status": status, "stop_s": time.monotonic() - t0}))
"""


@pytest.mark.daq
def test_sigint_stops_sim_daq_started_by_a_sigint_ignoring_parent() -> None:
    """The shortest of the Ctrl-C scenarios (``test_signal_stops_cleanly[SIGINT]``), run from a
    parent that ignores SIGINT as a background job of a script does: ``nbvs sim-daq`` keeps
    an inherited SIG_IGN, so only a child started with SIGINT at its default stops on it."""
    pytest.importorskip("nidaqmx")
    found = _ignoring_sigint(_SIM_DAQ, timeout_s=120)
    assert found["parent_ignores"] is True, found
    assert found["ready"].startswith("sim-daq: listening on 127.0.0.1:"), found
    assert found["status"] == 0, found
    assert found["stop_s"] < 10.0, found


def test_sigint_helper_is_a_no_op_when_sigint_is_not_ignored(tmp_path: Path) -> None:
    """A parent with SIGINT at its default (a foreground terminal) runs argv unchanged."""
    script = (
        "import json, signal, sys\n"
        "signal.signal(signal.SIGINT, signal.SIG_DFL)\n"
        "from nbvs_ros.procs import sigint_ignored, with_default_sigint\n"
        "print(json.dumps([sigint_ignored(), with_default_sigint(['sleep', '1'])]))\n"
    )
    out = subprocess.run([PY, "-c", script], env=_env(), capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == [False, ["sleep", "1"]]


_HOLD_LEASE = """
import sys
from nbvs_ros.procs import allocate_domain_id
lease = allocate_domain_id(start=int(sys.argv[1]))
print(lease.domain_id, flush=True)
sys.stdin.read()  # hold it until the test closes our stdin
"""


def test_domain_leases_are_unique_across_processes() -> None:
    """Two processes (two xdist workers) asking for the same start get different domains,
    and so do two leases of one process (the flock is per open file)."""
    from nbvs_ros.procs import allocate_domain_id

    start = 17
    holder = subprocess.Popen(
        [PY, "-c", _HOLD_LEASE, str(start)],
        env=_env(),
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None
        theirs = int(holder.stdout.readline())
        with allocate_domain_id(start=start) as mine, allocate_domain_id(start=start) as again:
            assert len({theirs, mine.domain_id, again.domain_id}) == 3
    finally:
        holder.communicate("", timeout=30)


def test_the_inherited_domain_is_never_handed_out(monkeypatch: pytest.MonkeyPatch) -> None:
    from nbvs_ros.procs import DOMAIN_RANGE, allocate_domain_id

    for k in (0, 5, len(DOMAIN_RANGE) - 1):
        monkeypatch.setenv("ROS_DOMAIN_ID", str(DOMAIN_RANGE[k]))
        with allocate_domain_id(start=k) as lease:
            assert lease.domain_id != DOMAIN_RANGE[k]


_SWALLOWED = r"""
import gc, os, signal, sys, weakref
sys.path.insert(0, sys.argv[1])
from nbvs_ros.procs import check_interrupt, interrupt_on_termination

interrupt_on_termination()

class Thing:
    pass

def on_collect(_ref):
    os.kill(os.getpid(), signal.SIGINT)  # the handler runs inside this weakref callback
    for _ in range(1000):  # bytecodes for the pending handler to run on
        pass

t = Thing()
ref = weakref.ref(t, on_collect)
del t
gc.collect()
print("carried on", flush=True)  # the KeyboardInterrupt could not propagate
try:
    check_interrupt()
except KeyboardInterrupt as exc:
    print(f"interrupted: {exc}", flush=True)
    sys.exit(130)
print("lost", flush=True)
"""


def test_a_sigint_swallowed_by_a_gc_callback_is_not_lost(tmp_path: Path) -> None:
    """A KeyboardInterrupt raised inside a weakref callback cannot propagate (seen in
    ``nbvs demo``: Ctrl-C during the report, the command exited 0, and Python printed a
    traceback); it is not printed, and check_interrupt() at the next safe point still ends
    the program as interrupted."""
    script = tmp_path / "swallowed.py"
    script.write_text(_SWALLOWED)
    # at a terminal's default SIGINT, also when this run ignores SIGINT (a background job:
    # the child would inherit that and never see its own SIGINT)
    out = subprocess.run(
        with_default_sigint([sys.executable, str(script), str(REPO)]),
        capture_output=True,
        text=True,
        timeout=60,
    )
    # the interrupt raised inside the callback is not printed as a traceback (nbvs_ros.procs
    # quiets exactly that unraisable one) and not lost
    assert "Traceback" not in out.stderr and "Exception ignored" not in out.stderr, out.stderr
    assert "carried on" in out.stdout, out.stdout
    assert "interrupted: signal 2" in out.stdout and "lost" not in out.stdout, out.stdout
    assert out.returncode == 130, (out.returncode, out.stdout, out.stderr)
