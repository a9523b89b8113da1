"""daq_rig over DDS, through the REAL nidaqmx library over REAL gRPC to a simulated device.

A real daq_rig process on the test's domain; the test plays the driver's part (command
blocks in piezo volts, at most 8 ahead of the acknowledgements, like z_piezo_driver) and
checks the photodiode blocks against the wiring of the device, the project's ``nbvs sim-daq``
(here read on its loopback ai1 = ao0 delayed by ``--latency-samples``; AO = piezo V /
amplifier gain), the faults on /nbvs/rig/fault and the RPCs the device received.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from nbvs_ros.launch import default_config_dir, rig_nodes
from nbvs_ros.procs import ros_env
from tests.backends.simdaq_proc import start_sim_daq

pytestmark = pytest.mark.late_lane

pytest.importorskip("nidaqmx")

GAIN = 15.0  # config/daq_rig.yaml amplifier_gain_v_per_v
RATE = 50e3
LATENCY = 4
WINDOW = 8


def daq_rig_argv(address: str, *extra: str) -> list[str]:
    # python -m: the worktree's code, also before the console script is installed
    return [
        sys.executable,
        "-m",
        "nbvs_ros.nodes.daq_rig",
        "--ros-args",
        "--params-file",
        str(default_config_dir() / "daq_rig.yaml"),
        "-p",
        f"grpc_address:={address}",
        *[a for x in extra for a in ("-p", x)],
    ]


class Driver:
    """The driver's side of the contract: publishes command blocks, collects the answers."""

    def __init__(self, node) -> None:
        from nbvs_msgs.msg import SignalBlock
        from std_msgs.msg import String

        from nbvs_ros.graph import BLOCK_QOS, COMMAND_QOS, EVENT_QOS, LATCHED_QOS, Topics

        self.node = node
        self.cond = threading.Condition()
        self.acks: dict[str, list] = {}
        self.faults: list[dict] = []
        self.info: dict | None = None
        self.pub = node.create_publisher(SignalBlock, Topics.COMMAND, COMMAND_QOS.profile())
        node.create_subscription(SignalBlock, Topics.PHOTODIODE, self._ack, BLOCK_QOS.profile())
        node.create_subscription(String, Topics.RIG_FAULT, self._fault, EVENT_QOS.profile())
        node.create_subscription(String, Topics.RIG_INFO, self._info, LATCHED_QOS.profile())

    def _ack(self, msg) -> None:
        with self.cond:
            self.acks.setdefault(msg.run_id, []).append(msg)
            self.cond.notify_all()

    def _fault(self, msg) -> None:
        with self.cond:
            self.faults.append(json.loads(msg.data))
            self.cond.notify_all()

    def _info(self, msg) -> None:
        with self.cond:
            self.info = json.loads(msg.data)
            self.cond.notify_all()

    def wait(self, pred, timeout: float, what: str) -> None:
        with self.cond:
            assert self.cond.wait_for(pred, timeout), f"timed out waiting for {what}"

    def fault_of(self, run_id: str) -> dict | None:
        return next((f for f in self.faults if f["run_id"] == run_id), None)

    def play(self, run_id: str, u_V: np.ndarray, n: int, stop_after: int | None = None):
        """Publish ``u_V`` in blocks of ``n`` (the last one shorter), window-paced."""
        from nbvs_ros.msgconv import make_block

        starts = list(range(0, u_V.size, n))
        for k, first in enumerate(starts):
            if stop_after is not None and k >= stop_after:
                return
            self.wait(
                lambda k=k: (
                    len(self.acks.get(run_id, [])) >= k - WINDOW + 1
                    or self.fault_of(run_id) is not None
                ),
                10.0,
                f"ack of block {k - WINDOW}",
            )
            if self.fault_of(run_id) is not None:
                return
            block = u_V[first : first + n]
            self.pub.publish(
                make_block(
                    run_id,
                    "command",
                    "V",
                    block,
                    first_sample_index=first,
                    sample_rate_hz=RATE,
                    block_index=k,
                    last=k == len(starts) - 1,
                    record_start_index=1000,
                    record_length=u_V.size - 2000,
                    surface="hard",
                    stamp=self.node.get_clock().now().to_msg(),
                )
            )


@pytest.fixture
def rig(ros_context, executor, processes, domain_id):
    from rclpy.node import Node

    daq = start_sim_daq("--latency-samples", str(LATENCY), env=ros_env(domain_id))
    # the photodiode input is the loopback: the blocks must be the commanded AO, delayed
    argv = daq_rig_argv(
        daq.address, "watchdog_s:=1.0", "ai_channel:=Dev1/ai1", "max_acquire_rate_hz:=5e6"
    )
    child = processes.start("daq_rig", argv)
    node = Node("fake_driver", context=ros_context)
    executor.add_node(node)
    driver = Driver(node)
    try:
        driver.wait(lambda: driver.info is not None, 60.0, "the rig info")
        # the node matched us: wait until our command publisher reaches it
        deadline = time.monotonic() + 20
        while driver.pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        yield driver, daq, child
    finally:
        daq.stop()


def piezo_run(nblocks: int, n: int, amp_V: float = 30.0) -> np.ndarray:
    k = np.arange(nblocks * n - n // 3)  # the last block is shorter
    return amp_V * np.sin(2 * np.pi * 300.0 * k / RATE) * np.hanning(k.size)


@pytest.mark.ros
def test_photodiode_blocks_answer_every_command_block_with_identical_indices(rig):
    driver, daq, child = rig
    info = driver.info
    assert info["latency_samples"] == LATENCY  # the device's configured delay, measured
    assert info["backend"] == "nidaqmx" and info["transport"] == "grpc"
    assert info["nidaqmx_version"] == "1.7.0" and info["ai_channel"] == "Dev1/ai1"
    u = piezo_run(14, 2000)
    driver.play("r1", u, 2000)
    driver.wait(lambda: any(m.last for m in driver.acks.get("r1", [])), 30, "the last block")
    acks = driver.acks["r1"]
    assert [m.block_index for m in acks] == list(range(14))
    assert [m.first_sample_index for m in acks] == list(range(0, u.size, 2000))
    assert [m.last for m in acks] == [False] * 13 + [True]
    assert all(m.record_start_index == 1000 and m.record_length == u.size - 2000 for m in acks)
    assert {m.signal for m in acks} == {"photodiode"} and {m.surface for m in acks} == {"hard"}
    ai = np.concatenate([np.frombuffer(m.data) for m in acks])
    # AO held 0 V before the run; the board delays it by LATENCY samples
    expect = np.concatenate((np.zeros(LATENCY), u / GAIN))[: u.size]
    np.testing.assert_allclose(ai, expect, rtol=0, atol=1e-15)
    assert driver.fault_of("r1") is None
    # a second run on the same node: the tasks were cleared, AO held 0 V in between
    driver.play("r2", u[:5000], 2000)
    driver.wait(lambda: any(m.last for m in driver.acks.get("r2", [])), 30, "run 2")
    assert daq.rpcs_equal("ClearTask", "CreateTask")


@pytest.mark.ros
def test_over_range_run_is_refused_before_anything_is_written(rig):
    driver, daq, child = rig
    writes = daq.rpcs("WriteAnalogF64")  # the start-up probe's
    u = piezo_run(3, 2000, amp_V=12.0 * GAIN)  # 12 V at AO, range +-10 V
    driver.play("over", u, 2000)
    driver.wait(lambda: driver.fault_of("over") is not None, 20, "the over-range fault")
    fault = driver.fault_of("over")
    assert fault["daqmx_error_code"] == -200561 and fault["channel"] == "Dev1/ao0"
    assert "Dev1/ao0" in fault["message"] and "ao_max_v" in fault["message"]
    assert fault["node"] == "daq_rig"
    time.sleep(0.5)
    assert daq.rpcs("WriteAnalogF64") == writes  # nothing written
    assert "over" not in driver.acks and child.returncode is None


@pytest.mark.ros
def test_server_killed_mid_run_is_a_fault_and_the_node_lives(rig):
    driver, daq, child = rig
    u = piezo_run(40, 2000)
    th = threading.Thread(target=driver.play, args=("kill", u, 2000), daemon=True)
    th.start()
    driver.wait(lambda: len(driver.acks.get("kill", [])) >= 3, 20, "the first acks")
    daq.kill()
    driver.wait(lambda: driver.fault_of("kill") is not None, 20, "the fault")
    th.join(15)
    fault = driver.fault_of("kill")
    assert "UNAVAILABLE" in fault["message"] and daq.address in fault["message"]
    assert fault["daqmx_error_code"] is None
    time.sleep(0.5)
    assert child.returncode is None
    log = "\n".join(child.lines)
    assert "ramp from" in log and "to 0 V failed" in log  # the 0 V write was attempted


@pytest.mark.ros
def test_watchdog_ramps_to_zero_when_commands_stop(rig):
    driver, daq, child = rig
    u = piezo_run(20, 2000)
    driver.play("wd", u, 2000, stop_after=6)
    finite = daq.rpcs("WaitUntilTaskDone")
    driver.wait(lambda: driver.fault_of("wd") is not None, 20, "the watchdog fault")
    assert "stopped for > 1 s" in driver.fault_of("wd")["message"]
    time.sleep(0.5)
    assert daq.rpcs("WaitUntilTaskDone") == finite + 1  # the finite ramp to 0 V played
    assert "AO ramped to 0 V" in "\n".join(child.lines) and child.returncode is None


def _acquire(driver, rate_Hz: float, n: int, run_id: str = "acq"):
    from nbvs_msgs.srv import AcquireSignal

    from nbvs_ros.graph import Topics

    if not hasattr(driver, "acq_cli"):
        driver.acq_cli = driver.node.create_client(AcquireSignal, Topics.RIG_ACQUIRE)
        assert driver.acq_cli.wait_for_service(timeout_sec=20.0)
    req = AcquireSignal.Request(run_id=run_id, sample_rate_hz=float(rate_Hz), n_samples=n)
    done = threading.Event()
    fut = driver.acq_cli.call_async(req)
    fut.add_done_callback(lambda _f: done.set())
    assert done.wait(60.0), "no answer from /nbvs/rig/acquire"
    return fut.result()


@pytest.mark.ros
def test_acquire_records_the_ai_alone_and_refuses_in_one_line(rig):
    driver, daq, child = rig
    assert driver.info["acquire"] is True
    assert driver.info["max_acquire_rate_hz"] == 5e6
    starts = daq.rpcs("StartTask")
    # the photodiode input is the loopback here: it reads the held ao0, 0 V after start-up
    r = _acquire(driver, 250e3, 300_000, "thermal-1")
    assert r.success, r.message
    v = np.frombuffer(r.record.data)
    assert v.size == 300_000 and not v.any()
    rec = r.record
    assert (rec.run_id, rec.unit, rec.signal, rec.sample_rate_hz) == (
        "thermal-1", "V", "photodiode", 250e3,
    )  # fmt: skip
    assert rec.last and rec.record_length == 300_000 and r.in_contact is False
    assert daq.rpcs_equal("ClearTask", "CreateTask")
    assert daq.rpcs("StartTask") == starts + 1  # one AI-only task, nothing generated
    for rate, n, needle in (
        (6e6, 100, "max_acquire_rate_hz"),
        (float("nan"), 100, "sample_rate_hz = nan"),
        (50e3, 2_000_001, "max_acquire_samples"),
        (50e3, 0, "max_acquire_samples"),
    ):
        r = _acquire(driver, rate, n)
        assert not r.success and needle in r.message and "\n" not in r.message, r.message
    for bad in ("../x", "/tmp/evil", "a" * 300, ""):  # ids that name the record and the log
        r = _acquire(driver, 50e3, 100, bad)
        assert not r.success and "run_id" in r.message and "\n" not in r.message, r.message
    # beyond the board's 2 MHz: DAQmx refuses, the answer carries the code, the node lives
    r = _acquire(driver, 3e6, 1000)
    assert not r.success and "DAQmx error -200077" in r.message and "\n" not in r.message
    assert _acquire(driver, 50e3, 100).success
    # while a run streams: refused (the watchdog ends the stalled run after 1 s)
    driver.play("busy", piezo_run(20, 2000), 2000, stop_after=6)
    r = _acquire(driver, 50e3, 100)
    assert not r.success and "busy is streaming" in r.message, r.message
    driver.wait(lambda: driver.fault_of("busy") is not None, 20, "the watchdog fault")
    assert _acquire(driver, 50e3, 100).success and child.returncode is None


@pytest.mark.ros
@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (("ao_channel:=Dev2/ao0",), "not on device"),
        (("prefill_blocks:=0",), "prefill_blocks"),
        (("ai_terminal_config:=DIFFERENTIAL",), "ai_terminal_config"),
    ],
)
def test_bad_parameters_are_one_line_and_exit_2(domain_id, extra, needle):
    out = subprocess.run(
        daq_rig_argv("127.0.0.1:1", *extra),
        env=ros_env(domain_id),
        capture_output=True,
        text=True,
        timeout=60,
    )
    lines = [ln for ln in (out.stdout + out.stderr).splitlines() if ln.strip()]
    assert out.returncode == 2, lines
    assert len(lines) == 1 and lines[0].startswith("error:") and needle in lines[0], lines


def test_start_graph_rig_choice():
    assert rig_nodes() == ("sim_plant", "xy_stage") and rig_nodes(sim=False) == ()
    assert rig_nodes(rig=("daq_rig", "xy_stage")) == ("daq_rig", "xy_stage")
    with pytest.raises(ValueError, match="unknown rig node recorder"):
        rig_nodes(rig=("recorder",))
