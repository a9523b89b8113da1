"""deflection_sensor: photodiode volts -> deflection (m) and force (N); a lifecycle node.

Subscribes raw photodiode blocks (``/nbvs/raw/photodiode``, V).  While active it publishes,
block for block with the same run id and sample indices, the deflection d = C_t V on
``/nbvs/deflection`` and the force F = K_t C_t V (Eq. 6) on ``/nbvs/force``.  Sample gaps
are never bridged: they are logged and passed on, so every consumer's assembler fails the run.
"""

from __future__ import annotations

from nbvs_msgs.msg import SignalBlock
from rclpy.lifecycle import LifecyclePublisher, TransitionCallbackReturn
from rclpy.lifecycle import Node as LifecycleNode

from ..core.compliance import deflection_from_volts, force_from_deflection
from ..core.rig import Calibration
from ..graph import BLOCK_QOS, Topics
from ..msgconv import derived_block
from ..stream import block_data
from .lifecycle import guard_transitions
from .params import Param, core_kwargs, declare, field_param
from .runner import run_node

_C = Calibration()
#: Read-only: the calibration is built once (a change mid-run would mix two scales in a run).
PARAMS = (
    field_param(
        _C,
        "spring_constant_N_per_m",
        "cantilever stiffness K_t (thermal-noise calibration)",
        "N/m",
        1e-4,
        1e3,
        read_only=True,
    ),
    field_param(
        _C,
        "sensitivity_m_per_V",
        "deflection sensitivity C_t (from a force curve on the hard reference)",
        "m/V",
        1e-12,
        1e-3,
        read_only=True,
    ),
    Param(
        "spring_constant_stderr_n_per_m",
        0.0,
        "standard error of K_t for the uncertainty budget (0 = unknown)",
        "N/m",
        0.0,
        1e3,
        read_only=True,
    ),
    Param(
        "sensitivity_stderr_m_per_v",
        0.0,
        "standard error of C_t for the uncertainty budget (0 = unknown)",
        "m/V",
        0.0,
        1e-3,
        read_only=True,
    ),
)


class DeflectionSensor(LifecycleNode):
    def __init__(self) -> None:
        super().__init__("deflection_sensor")
        guard_transitions(self)
        self.p = declare(self, PARAMS)
        self.calibration = Calibration(**core_kwargs(Calibration, PARAMS, self.p))
        self.pub_d: LifecyclePublisher | None = None
        self.pub_f: LifecyclePublisher | None = None
        self.create_subscription(SignalBlock, Topics.PHOTODIODE, self.on_raw, BLOCK_QOS.profile())
        self.expected: dict[str, int] = {}
        self.get_logger().info(
            f"K_t = {self.calibration.spring_constant_N_per_m:g} N/m, C_t = "
            f"{self.calibration.sensitivity_m_per_V:g} m/V; configure + activate to stream"
        )

    # -- lifecycle: publishers live from configure to cleanup; activation gates them -------
    def on_configure(self, state) -> TransitionCallbackReturn:
        qos = BLOCK_QOS.profile()
        self.pub_d = self.create_lifecycle_publisher(SignalBlock, Topics.DEFLECTION, qos)
        self.pub_f = self.create_lifecycle_publisher(SignalBlock, Topics.FORCE, qos)
        return super().on_configure(state)

    def on_activate(self, state) -> TransitionCallbackReturn:
        self.get_logger().info("streaming deflection and force")
        return super().on_activate(state)

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self.get_logger().info("streaming stopped")
        return super().on_deactivate(state)

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        for pub in (self.pub_d, self.pub_f):
            if pub is not None:
                self.destroy_lifecycle_publisher(pub)
        self.pub_d = self.pub_f = None
        return super().on_cleanup(state)

    def on_raw(self, msg: SignalBlock) -> None:
        pub_d, pub_f = self.pub_d, self.pub_f
        if pub_d is None or pub_f is None or not pub_d.is_activated:
            return
        want = self.expected.get(msg.run_id, 0)
        if msg.first_sample_index != want:
            self.get_logger().error(
                f"run {msg.run_id}: photodiode gap, expected sample {want}, got "
                f"{msg.first_sample_index}; the run is invalid"
            )
        v = block_data(msg)
        self.expected[msg.run_id] = msg.first_sample_index + v.size
        if msg.last:
            self.expected.pop(msg.run_id, None)
        pub_d.publish(
            derived_block(msg, "deflection", "m", deflection_from_volts(v, self.calibration))
        )
        pub_f.publish(derived_block(msg, "force", "N", force_from_deflection(v, self.calibration)))


def main() -> int:
    return run_node(DeflectionSensor, num_threads=1)


if __name__ == "__main__":
    raise SystemExit(main())
