"""A child-process peer for DDS tests: echoes SignalBlocks and serves SelectSurface.

Run as ``python -m tests.helpers.echo_node``; prints READY once its endpoints exist.
"""

from __future__ import annotations

import array

import rclpy
from nbvs_msgs.msg import SignalBlock
from nbvs_msgs.srv import SelectSurface
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy


class Echo(Node):
    def __init__(self) -> None:
        super().__init__("echo")
        qos = QoSProfile(
            depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
        )
        self.pub = self.create_publisher(SignalBlock, "/test/echo_out", qos)
        self.sub = self.create_subscription(SignalBlock, "/test/echo_in", self.on_block, qos)
        self.srv = self.create_service(SelectSurface, "/test/select_surface", self.on_select)

    def on_block(self, msg: SignalBlock) -> None:
        out = SignalBlock()
        out.run_id = msg.run_id + "-echo"
        out.first_sample_index = msg.first_sample_index
        out.sample_rate_hz = msg.sample_rate_hz
        out.unit = msg.unit
        # Doubled samples prove the payload went through this process.
        out.data = array.array("d", (2.0 * x for x in msg.data))
        self.pub.publish(out)

    def on_select(self, req: SelectSurface.Request, resp: SelectSurface.Response):
        resp.success = req.surface in ("soft", "hard")
        resp.surface = req.surface
        resp.message = "ok" if resp.success else f"unknown surface {req.surface!r}"
        return resp


def main() -> None:
    rclpy.init()
    node = Echo()
    print("READY", flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
