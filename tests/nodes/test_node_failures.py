"""Killing any node mid-session: ``nbvs measure`` against ``nbvs launch --sim`` fails fast,
naming the node as reported by the launcher, the launcher stops the rest cleanly, nothing is
left running, and the piezo output ends ramped to 0 V.

One graph start per killed node (the one kill matrix of the suite).  The sessions are short
(1 s trajectories at 3 kHz, the plant paced in real time: ``SHORT_RUN_PARAMS``): no fit
number is asserted here.  Killing the recorder also checks what
``nbvs bag info`` and ``nbvs bag recover`` make of the bag it left.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
from nbvs_msgs.msg import SignalBlock
from rclpy.node import Node

from nbvs_ros.bag import BagReader, deserialize
from nbvs_ros.graph import COMMAND_QOS, LAUNCHED_NODES, Topics
from nbvs_ros.stream import block_data
from tests.commands.cli_procs import Cli, cli_env
from tests.helpers.launched import NBVS, Launched, short_run_config
from tests.nodes.graph_helpers import pid_alive

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.fault]

#: The session: a 1 s trajectory (the paper's 6 s is for the fit tests); its rate and band
#: are the launched nodes' (short_run_config).
MEASURE_FLAGS = ("--no-report", "--duration", "1")
#: How soon after the kill the session must have failed (s): a bound, not a speed target
#: (the launcher's announcement is checked below), kept under Fast DDS's
#: default 20 s participant lease so that waiting out a lease would fail it, loose enough for
#: a loaded 2-core machine.
NOTICED_WITHIN_S = 15.0
#: The MCAP chunk the recorder was writing is what a crash may cost (README): 2 MiB, plus
#: the chunk's framing.
MAX_BYTES_LOST = 2 * 1024 * 1024 + 64 * 1024


@pytest.mark.parametrize("victim", LAUNCHED_NODES)
def test_killing_a_node_fails_the_session(
    victim, tmp_path, ros_context, executor, domain_id, fault_ledger
):
    with fault_ledger.inject("kill", victim) as box:
        box["bytes_lost"] = _kill_and_check(victim, tmp_path, ros_context, executor, domain_id)


def _kill_and_check(victim: str, tmp_path: Path, ros_context, executor, domain_id: int) -> int:
    """Bytes the kill cost the bag (recorder only, else 0)."""
    node = Node("test_kill", context=ros_context)
    executor.add_node(node)
    last_volts: dict[str, float] = {}  # run id -> last commanded sample seen (V)
    node.create_subscription(
        SignalBlock,
        Topics.COMMAND,
        lambda m: last_volts.__setitem__(m.run_id, float(block_data(m)[-1])),
        COMMAND_QOS.profile(),
    )
    session = f"kill-{victim}"
    out = tmp_path / "out.json"
    launch = Launched(domain_id, tmp_path, "--config-dir", str(short_run_config(tmp_path)))
    measure = None
    try:
        pids = launch.node_pids()
        measure = Cli(
            ["measure", "--json", str(out), "--session-id", session, *MEASURE_FLAGS],
            tmp_path,
            cli_env(ROS_DOMAIN_ID=str(domain_id)),
            "measure",
        )
        # The recorder dies once its bag has some chunks to recover.
        iteration = 2 if victim == "recorder" else 1
        measure.wait_for(rf"iteration {iteration}: AC part E2", 180)
        os.kill(pids[victim], signal.SIGKILL)
        t_kill = time.monotonic()
        err = _first_error_line(measure, 60)
        took = time.monotonic() - t_kill
        assert measure.wait(60) == 1, measure.output()
        assert launch.wait(60) == 1, launch.output()[-3000:]
    finally:
        if measure is not None:
            measure.close()
        launch.close()

    # measure names the killed node, from the launcher's announcement (not guessed from the
    # graph: a survivor slow to leave the graph on a loaded machine was once named by that
    # fallback), within the bound, and names no other node.
    assert victim in err, measure.output()
    assert not [n for n in LAUNCHED_NODES if n != victim and n in err], err
    assert "reported by nbvs launch" in err, err
    assert took < NOTICED_WITHIN_S, f"noticed {took:.1f} s after the kill: {err}"
    result = json.loads(out.read_text())
    assert result["ok"] is False and victim in result["error"], result

    # The launcher saw the death and stopped every survivor cleanly on SIGINT (none killed
    # by the stop's escalation); nothing of any node's process group is left.
    assert re.search(rf"node {victim} exited with status -9", launch.output())
    codes = launch.stopped_codes()
    assert sorted(codes) == sorted(LAUNCHED_NODES), codes
    assert codes.pop(victim) == -9
    unclean = {name: c for name, c in codes.items() if c != 0}
    assert not unclean, "; ".join(
        f"{n} exited {c}: {launch.node_log(n)[-600:]}" for n, c in unclean.items()
    )
    for pid in pids.values():
        assert not pid_alive(pid)
        with pytest.raises(ProcessLookupError):
            os.killpg(pid, 0)

    _check_piezo_at_zero(victim, last_volts, launch)
    if victim == "recorder":
        return _check_recover(tmp_path / "bags" / session)
    return 0


def _first_error_line(measure: Cli, timeout_s: float) -> str:
    """measure's last ``error:`` line, as soon as it printed one."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        err = [ln for ln in measure.stderr().splitlines() if ln.startswith("error:")]
        if err:
            return err[-1]
        if measure.popen.poll() is not None:
            break
        time.sleep(0.05)
    err = [ln for ln in measure.stderr().splitlines() if ln.startswith("error:")]
    assert err, f"measure printed no error line:\n{measure.output()}"
    return err[-1]


def _check_piezo_at_zero(victim: str, last_volts: dict[str, float], launch: Launched) -> None:
    assert last_volts, "no command seen"
    cut = [run for run, v in last_volts.items() if v != 0.0]
    if victim == "z_piezo_driver":
        # The driver cannot ramp: a run it left mid-way is ramped down by the rig's side
        # (the plant's shutdown or watchdog); a driver killed between runs left 0 V anyway.
        plant = launch.node_log("sim_plant")
        for run in cut:
            if f"run {run}: playing" not in plant:
                # The plant never got the run's first block (the driver died with it
                # unacknowledged): its piezo stayed at the previous run's final 0 V.
                continue
            assert re.search(rf"run {run}\S*.*piezo ramped from \S+ V to 0 V", plant), plant
        return
    # The driver ramped every run to 0 V, the one cut short included: seen on the command
    # topic, or - when the plant died with the final blocks unacknowledged, so DDS never
    # delivered them to this probe either - stated by the driver for that very run.  Its
    # commanded output at exit is 0 V.
    driver = launch.node_log("z_piezo_driver")
    assert "shutting down: output idle at 0 V" in driver, driver[-1500:]
    runs = list(last_volts)  # in the order first seen: the runs are played one by one
    for run in cut:
        if run == runs[-1]:
            # The last run: the driver's output at exit is its last commanded sample, and
            # it says 0 V (the run's final blocks, the ramp, can die unacknowledged with
            # the graph's stop before this probe gets them).
            continue
        assert re.search(rf"run {run} (aborted at|stopped at sample) .*ramped to 0 V", driver), (
            f"{last_volts}; driver log: {driver[-1500:]}"
        )


def _check_recover(bag: Path) -> int:
    """The bag of a killed recorder: ``bag info`` says what is missing and how to recover,
    ``bag recover`` rebuilds whole chunks; the bytes the crash cost (at most one chunk)."""
    info = subprocess.run(
        [NBVS, "bag", "info", str(bag)], capture_output=True, text=True, timeout=60
    )
    assert info.returncode == 0 and "Traceback" not in info.stderr, info.stderr
    assert "missing:" in info.stdout and "nbvs bag recover" in info.stdout, info.stdout
    rec = subprocess.run(
        [NBVS, "bag", "recover", str(bag)], capture_output=True, text=True, timeout=120
    )
    assert rec.returncode == 0, rec.stderr
    assert "lost" in rec.stdout
    reader = BagReader(bag)
    assert reader.complete
    # Every recovered run's blocks are contiguous from block 0: whole chunks came back.
    seen: dict[tuple[str, str], list[int]] = {}
    for topic, typ, _t, data in reader.messages([Topics.FORCE, Topics.COMMAND]):
        m = deserialize(typ, data)
        seen.setdefault((topic, m.run_id), []).append(m.block_index)
    assert seen, "nothing recovered"
    for key, idx in seen.items():
        assert idx == list(range(len(idx))), key
    assert list(bag.glob("*.damaged")), "the damaged file must be kept"
    # What the crash cost: the unreadable tail after the last complete chunk, as recover
    # reports it.
    m = re.search(r"(\d+) bytes after the last complete chunk were unreadable", rec.stdout)
    lost = int(m.group(1)) if m else 0
    assert lost <= MAX_BYTES_LOST, rec.stdout
    return lost
