"""Two processes over real DDS: an nbvs_msgs topic round trip and an nbvs_msgs service call."""

from __future__ import annotations

import array
import sys
import threading
import time

import numpy as np
import pytest

from tests.conftest import REPO

pytestmark = pytest.mark.ros


def wait_for(pred, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def test_topic_and_service_round_trip(ros_context, executor, processes):
    from nbvs_msgs.msg import SignalBlock
    from nbvs_msgs.srv import SelectSurface
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    child = processes.start("echo", [sys.executable, "-m", "tests.helpers.echo_node"], cwd=REPO)
    wait_for(lambda: "READY" in child.lines or child.returncode is not None, 30, "echo READY")
    assert child.returncode is None, "\n".join(child.lines)

    node = Node("probe", context=ros_context)
    executor.add_node(node)
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    got: list[SignalBlock] = []
    arrived = threading.Event()

    def on_echo(msg: SignalBlock) -> None:
        got.append(msg)
        arrived.set()

    node.create_subscription(SignalBlock, "/test/echo_out", on_echo, qos)
    pub = node.create_publisher(SignalBlock, "/test/echo_in", qos)
    wait_for(
        lambda: pub.get_subscription_count() > 0 and node.count_publishers("/test/echo_out") > 0,
        20,
        "discovery of the echo node",
    )

    x = np.linspace(-1.0, 1.0, 5000)
    msg = SignalBlock(run_id="r1", unit="V", first_sample_index=12345, sample_rate_hz=50e3)
    msg.data = array.array("d", x.tobytes())
    # Late-joining matches can drop the first sample on RELIABLE volatile: resend until echoed.
    for _ in range(50):
        pub.publish(msg)
        if arrived.wait(0.2):
            break
    assert got, "no echo received over DDS"
    echo = got[0]
    assert echo.run_id == "r1-echo"
    assert echo.first_sample_index == 12345
    np.testing.assert_array_equal(np.frombuffer(echo.data), 2.0 * x)

    client = node.create_client(SelectSurface, "/test/select_surface")
    assert client.wait_for_service(timeout_sec=20.0)
    ok = client.call(SelectSurface.Request(surface="hard"), timeout_sec=10.0)
    assert ok is not None and ok.success and ok.surface == "hard"
    bad = client.call(SelectSurface.Request(surface="glass"), timeout_sec=10.0)
    assert bad is not None and not bad.success and "glass" in bad.message
