"""deflection_sensor: photodiode volts -> deflection (m) and force (N); a lifecycle node.

Subscribes raw photodiode blocks (``/nbvs/raw/photodiode``, V).  While active it publishes,
block for block with the same run id and sample indices, the deflection d = C_t V on
``/nbvs/deflection`` and the force F = K_t C_t V (Eq. 6) on ``/nbvs/force``.  Sample gaps
are never bridged: they are logged and passed on, so every consumer's assembler fails the run.
"""

from __future__ import annotations

from nbvs_msgs.msg import SignalBlock
from rclpy.lifecycle import Node as LifecycleNode
from rclpy.lifecycle import TransitionCallbackReturn

from ..core.rig import Calibration
from .blocks import BLOCK_QOS, Topics, block_data, make_block
from .params import Param, declare
from .runner import run_node

_C = Calibration()
PARAMS = (
    Param("spring_constant_n_per_m", _C.spring_constant_N_per_m,
          "cantilever stiffness K_t (thermal-noise calibration)", "N/m", 1e-4, 1e3),
    Param("sensitivity_m_per_v", _C.sensitivity_m_per_V,
          "deflection sensitivity C_t (from a force curve on the hard reference)", "m/V",
          1e-12, 1e-3),
)


class DeflectionSensor(LifecycleNode):
    def __init__(self) -> None:
        super().__init__("deflection_sensor")
        self.p = declare(self, PARAMS)
        self.calibration = Calibration(self.p["spring_constant_n_per_m"],
                                       self.p["sensitivity_m_per_v"])
        self.pub_d = self.create_lifecycle_publisher(SignalBlock, Topics.DEFLECTION, BLOCK_QOS)
        self.pub_f = self.create_lifecycle_publisher(SignalBlock, Topics.FORCE, BLOCK_QOS)
        self.create_subscription(SignalBlock, Topics.PHOTODIODE, self.on_raw, BLOCK_QOS)
        self.streaming = False
        self.expected: dict[str, int] = {}
        self.get_logger().info(
            f"K_t = {self.calibration.spring_constant_N_per_m:g} N/m, C_t = "
            f"{self.calibration.sensitivity_m_per_V:g} m/V; configure + activate to stream")

    def on_activate(self, state) -> TransitionCallbackReturn:
        self.streaming = True
        self.get_logger().info("streaming deflection and force")
        return super().on_activate(state)

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self.streaming = False
        self.get_logger().info("streaming stopped")
        return super().on_deactivate(state)

    def on_raw(self, msg: SignalBlock) -> None:
        if not self.streaming:
            return
        want = self.expected.get(msg.run_id, 0)
        if msg.first_sample_index != want:
            self.get_logger().error(
                f"run {msg.run_id}: photodiode gap, expected sample {want}, got "
                f"{msg.first_sample_index}; the run is invalid")
        v = block_data(msg)
        self.expected[msg.run_id] = msg.first_sample_index + v.size
        if msg.last:
            self.expected.pop(msg.run_id, None)
        ct = self.calibration.sensitivity_m_per_V
        kt = self.calibration.spring_constant_N_per_m
        common = dict(first_sample_index=msg.first_sample_index,
                      sample_rate_hz=msg.sample_rate_hz, block_index=msg.block_index,
                      last=msg.last, record_start_index=msg.record_start_index,
                      record_length=msg.record_length, surface=msg.surface,
                      stamp=msg.header.stamp)
        self.pub_d.publish(make_block(msg.run_id, "deflection", "m", ct * v, **common))
        self.pub_f.publish(make_block(msg.run_id, "force", "N", kt * ct * v, **common))


def main() -> int:
    return run_node(DeflectionSensor, num_threads=1)


if __name__ == "__main__":
    raise SystemExit(main())
