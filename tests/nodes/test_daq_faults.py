"""DAQ faults mid-session on the NI-DAQmx path, through the real nidaqmx library over real gRPC.

The whole graph runs with daq_rig and xy_stage (backend daq) in sim_plant's place, talking
to the project's simulated board ``nbvs sim-daq``; the session is the project's own
SessionClient, in this process.  Each fault - the board's server SIGKILLed mid-learning, a
read timeout, an AO underflow, an over-range write - must fail the session within seconds
with one line naming the cause (the DAQmx code or the dead server, and the channel), leave
the driver's last commanded output at 0 V, keep daq_rig alive (a following run works once
the board is healthy) and leave no process behind (the conftest orphan check, sim-daq
included: it runs on the test's ROS_DOMAIN_ID).
"""

from __future__ import annotations

import json
import os
import re
import threading
import time

import pytest
from rclpy.node import Node

from nbvs_ros.msgconv import trajectory_spec
from nbvs_ros.session import SessionOptions
from nbvs_ros.session.results import error_fields
from tests.nodes.graph_helpers import DaqGraph, run_session_in_thread

pytest.importorskip("nidaqmx")
pytestmark = [pytest.mark.late_lane, pytest.mark.ros, pytest.mark.slow, pytest.mark.fault]

#: A sample count (per channel, all tasks since the board started) inside the first learning
#: run: before it come daq_rig's latency probe (~2 300 samples) and the soft hold run
#: (112 500 + a 10 000 tail); the learning run of the 1 s trajectory (with the session's
#: 1 s preroll) is 107 500 samples long: [~125 000, ~242 000].
INSIDE_FIRST_RUN = 150_000


#: The recorder closes a session that ended with an incomplete run after drain_s (10 s by
#: default): short, so the session after a fault may start at once.
OVERRIDES = {"recorder": {"drain_s": 1.0}}


def short_session(session_id: str) -> SessionOptions:
    return SessionOptions(
        session_id=session_id, spec=trajectory_spec(duration_s=1.0), max_iterations=2
    )


class Probe:
    """The test's node: the last commanded sample per run and the rig faults."""

    def __init__(self, ros_context, executor) -> None:
        from nbvs_msgs.msg import SignalBlock
        from std_msgs.msg import String

        from nbvs_ros.graph import BLOCK_QOS, COMMAND_QOS, EVENT_QOS, Topics
        from nbvs_ros.stream import block_data

        self.node = Node("test_daq_faults", context=ros_context)
        executor.add_node(self.node)
        self.lock = threading.Lock()
        self.last_V: dict[str, float] = {}  # run id -> last commanded sample (V at the piezo)
        self.ended: set[str] = set()  # runs whose last block was commanded
        self.faults: list[dict] = []
        self.n: dict[str, int] = {}  # run id -> samples commanded so far
        self.t_last: dict[str, float] = {}  # run id -> when its latest block arrived
        self.acked: dict[str, int] = {}  # run id -> samples the rig answered on the photodiode
        self.first_fault_t: float | None = None

        def on_command(m) -> None:
            with self.lock:
                self.last_V[m.run_id] = float(block_data(m)[-1])
                self.n[m.run_id] = m.first_sample_index + len(block_data(m))
                self.t_last[m.run_id] = time.monotonic()
                if m.last:
                    self.ended.add(m.run_id)

        def on_fault(m) -> None:
            with self.lock:
                self.faults.append(json.loads(m.data))
                if self.first_fault_t is None:
                    self.first_fault_t = time.monotonic()

        self.node.create_subscription(
            SignalBlock, Topics.COMMAND, on_command, COMMAND_QOS.profile()
        )
        self.node.create_subscription(String, Topics.RIG_FAULT, on_fault, EVENT_QOS.profile())

        def on_photodiode(m) -> None:
            with self.lock:
                self.acked[m.run_id] = m.first_sample_index + len(block_data(m))

        self.node.create_subscription(
            SignalBlock, Topics.PHOTODIODE, on_photodiode, BLOCK_QOS.profile()
        )


def wait_for(pred, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


def run_session(graph: DaqGraph, opts: SessionOptions, timeout: float = 60.0) -> dict:
    th, box = run_session_in_thread(graph, opts)
    th.join(timeout)
    assert not th.is_alive(), f"session {opts.session_id} did not end in {timeout:g} s"
    return box


def fail_session(graph: DaqGraph, probe: Probe, sid: str, inject=None) -> dict:
    """Run a session; when ``inject`` is given, call ``inject(graph)`` once the rig has
    played 40 000 samples of the first learning run (past the preroll, the board streams).
    The session must fail.  Returns its box with ``t_fault``: when the fault happened (the
    injection, the board's log of it, or the first rig fault seen)."""
    th, box = run_session_in_thread(graph, short_session(sid))
    if inject is not None:
        wait_for(
            lambda: probe.acked.get(f"{sid}-it01-soft", 0) > 40_000 or "error" in box,
            60,
            "the first learning run",
        )
        assert "error" not in box, box["error"]
        inject(graph)
        box["t_fault"] = time.monotonic()
    th.join(60)
    assert not th.is_alive(), "the session did not notice the fault"
    assert "error" in box, "the session succeeded through a DAQ fault"
    if "t_fault" not in box:
        box["t_fault"] = graph.daq.first("fired") or probe.first_fault_t or box["error_t"]
    took = box["error_t"] - box["t_fault"]
    m = re.search(rf"run ({sid}-\S+) failed", box["error"])
    assert m, f"the error names no run: {box['error']}"
    run = box["run"] = m.group(1)
    # the driver's ramp to 0 V of the failed run, as the command topic carried it
    box["zero_after_s"] = probe.t_last.get(run, 0.0) - box["t_fault"]
    print(
        f"\n{sid}: failed {took:.2f} s after the fault (run {run}: last command "
        f"{probe.last_V.get(run)} V, {box['zero_after_s']:.2f} s after it): {box['error']}"
    )
    assert "\n" not in box["error"]
    return box


def check_fast_and_at_zero(
    graph: DaqGraph, probe: Probe, box: dict, detect_s: float, board_ramp: bool = True
) -> None:
    """The failed run's commanded output was ramped to 0 V within a second of the fault being
    detectable (``detect_s`` after it), daq_rig said why in one line (and ramped its AO to
    0 V when the board still answers), and the session failed within seconds."""
    run = box["run"]
    assert probe.last_V.get(run) == 0.0, f"run {run} ended at {probe.last_V.get(run)} V"
    assert box["zero_after_s"] < detect_s + 1.0, box["zero_after_s"]
    rig = [ln for ln in graph.child("daq_rig").lines if f"run {run} refused" in ln]
    assert len(rig) == 1, graph.log("daq_rig")[-2000:]
    if board_ramp:
        assert rig[0].endswith("(AO ramped to 0 V)"), rig[0]
    else:  # the board is gone: a 0 V write mid-run was tried and failed (none when the run
        # was still opening its tasks: nothing played, AO held the previous run's 0 V)
        assert "(AO ramped to 0 V)" not in rig[0], rig[0]
        if "(ramp from" in rig[0]:
            assert "to 0 V failed" in rig[0], rig[0]
    # Measured: ~3 s from the learner's failure to its action result in this process, then
    # up to 2.5 s closing the bag (session._abandon): the session layer's, not the DAQ's.
    took = box["error_t"] - box["t_fault"]
    assert took < detect_s + 8.0, f"the session failed {took:.1f} s after the fault"


def check_ended_at_zero(graph: DaqGraph, probe: Probe) -> None:
    """The driver's last commanded output of every run is 0 V: seen on the command topic or,
    for a run cut short whose final blocks the probe did not get, stated by the driver."""
    driver = graph.log("z_piezo_driver")
    assert probe.last_V, "no command seen"
    for run, volts in probe.last_V.items():
        if volts != 0.0:
            assert re.search(
                rf"run {run} (aborted at|stopped at sample) .*ramped to 0 V", driver
            ), f"run {run} ended at {volts} V; driver: {driver[-1500:]}"
    assert "shutting down: output idle at 0 V" in driver, driver[-1500:]


def check_reaped(graph: DaqGraph, codes: dict[str, int]) -> None:
    unclean = {name: c for name, c in codes.items() if c != 0}
    assert not unclean, "; ".join(f"{n} exited {c}" for n, c in unclean.items())
    for pid in graph.pids():
        with pytest.raises(ProcessLookupError):
            os.killpg(pid, 0)


def test_sim_daq_killed_mid_learning(ros_context, executor, domain_id, fault_ledger):
    with fault_ledger.inject("daq_server_killed", "sim-daq SIGKILLed in learning run 1"):
        probe = Probe(ros_context, executor)
        graph = DaqGraph(domain_id, probe.node, overrides=OVERRIDES)
        try:
            address = graph.daq.address
            box = fail_session(graph, probe, "dk", inject=lambda g: g.daq.kill())
            assert "UNAVAILABLE" in box["error"] and address in box["error"], box["error"]
            assert error_fields(box["error"]) == {}  # no DAQmx code: the server is gone
            check_fast_and_at_zero(graph, probe, box, detect_s=0.0, board_ramp=False)
            assert graph.group.first_dead() is None  # daq_rig and all nodes live on
            # the board is back on the same address: the next session runs through
            graph.restart_daq()
            again = run_session(graph, short_session("dk-again"))
            assert "error" not in again, again["error"]
        finally:
            codes = graph.stop()
        check_ended_at_zero(graph, probe)
        check_reaped(graph, codes)


@pytest.mark.parametrize(
    ("kind", "code", "channel"),
    [("read-timeout", -200284, "Dev1/ai0"), ("underflow", -200290, "Dev1/ao0")],
)
def test_board_fault_in_learning_fails_the_session(
    kind, code, channel, ros_context, executor, domain_id, fault_ledger
):
    with fault_ledger.inject(f"daq_{kind}", f"sim-daq --fault {kind}@{INSIDE_FIRST_RUN}"):
        probe = Probe(ros_context, executor)
        graph = DaqGraph(
            domain_id, probe.node, "--fault", f"{kind}@{INSIDE_FIRST_RUN}", overrides=OVERRIDES
        )
        try:
            box = fail_session(graph, probe, kind[:2])
            assert graph.daq.first("fired") is not None, "the fault never fired"
            assert box["run"] == f"{kind[:2]}-it01-soft"  # the first learning run
            assert str(code) in box["error"] and channel in box["error"], box["error"]
            # The code is kept machine-readable in the session result (and the bag's end event).
            assert error_fields(box["error"]) == {"daqmx_error_code": code}
            # a stalled acquisition is a timeout only after daq_rig's read_timeout_s (2 s)
            check_fast_and_at_zero(graph, probe, box, detect_s=2.0 if kind == "read-timeout" else 0)
            assert graph.group.first_dead() is None
            # the fault fired once: the same board and daq_rig run the next session
            again = run_session(graph, short_session(f"{kind[:2]}-again"))
            assert "error" not in again, again["error"]
        finally:
            codes = graph.stop()
        check_ended_at_zero(graph, probe)
        check_reaped(graph, codes)


def test_over_range_write_fails_the_session(ros_context, executor, domain_id, fault_ledger):
    # daq_rig told a 2 V/V amplifier: the piezo volts of the runs need > 10 V at AO
    with fault_ledger.inject("daq_over_range", "daq_rig amplifier_gain_v_per_v 2"):
        probe = Probe(ros_context, executor)
        overrides = {**OVERRIDES, "daq_rig": {"amplifier_gain_v_per_v": 2.0}}
        graph = DaqGraph(domain_id, probe.node, overrides=overrides)
        try:
            box = fail_session(graph, probe, "or")
            assert "-200561" in box["error"] and "Dev1/ao0" in box["error"], box["error"]
            assert error_fields(box["error"]) == {"daqmx_error_code": -200561}
            assert "not written" in box["error"] and "amplifier gain 2" in box["error"]
            check_fast_and_at_zero(graph, probe, box, detect_s=0.0)
            assert graph.group.first_dead() is None
            assert graph.daq.rpcs("WriteAnalogF64") > 0
        finally:
            codes = graph.stop()
        check_ended_at_zero(graph, probe)
        check_reaped(graph, codes)
