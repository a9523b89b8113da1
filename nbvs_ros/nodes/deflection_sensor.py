"""deflection_sensor: photodiode volts -> deflection (m) and force (N); a lifecycle node.

Subscribes raw photodiode blocks (``/nbvs/raw/photodiode``, V).  While active it publishes,
block for block with the same run id and sample indices, the deflection d = C_t V on
``/nbvs/deflection`` and the force F = K_t C_t V (Eq. 6) on ``/nbvs/force``.  Sample gaps
are never bridged: they are logged and passed on, so every consumer's assembler fails the run.

The calibration (``spring_constant_n_per_m``, ``sensitivity_m_per_v`` and their stderrs) can
be set while the node runs - that is how a session applies a fresh calibration (``nbvs demo
--calibrate``) - but only between runs: a change while a run's blocks are streaming would
mix two scales in one record, and is refused naming the run.  Each block is converted with
the calibration in force when its run began.
"""

from __future__ import annotations

import time
from typing import Any

from nbvs_msgs.msg import SignalBlock
from rcl_interfaces.msg import SetParametersResult
from rclpy.lifecycle import LifecyclePublisher, TransitionCallbackReturn
from rclpy.lifecycle import Node as LifecycleNode

from ..core.identification.compliance import deflection_from_volts, force_from_deflection
from ..core.model.rig import Calibration
from ..graph import BLOCK_QOS, Topics
from ..msgconv import derived_block
from ..stream import block_data
from .lifecycle import guard_transitions
from .params import calibration_params, core_kwargs, declare
from .runner import run_node

#: Settable between runs (a change during a run is refused: it would mix two scales in it).
PARAMS = calibration_params()
CALIBRATION_PARAMS = frozenset(p.name for p in PARAMS)
#: A run without a block for this long (s) is no longer streaming (it was cut short).
STALE_RUN_S = 5.0


class DeflectionSensor(LifecycleNode):
    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("deflection_sensor", **node_kwargs)
        guard_transitions(self)
        self.p = declare(self, PARAMS)
        self.calibration = Calibration(**core_kwargs(Calibration, PARAMS, self.p))
        self.pub_d: LifecyclePublisher | None = None
        self.pub_f: LifecyclePublisher | None = None
        self.create_subscription(SignalBlock, Topics.PHOTODIODE, self.on_raw, BLOCK_QOS.profile())
        self.expected: dict[str, int] = {}
        # the calibration of each run in flight (taken at its first block)
        self.run_calibration: dict[str, Calibration] = {}
        self.last_block_t: dict[str, float] = {}
        self.add_on_set_parameters_callback(self.on_set)
        self.add_post_set_parameters_callback(self.after_set)
        self.get_logger().info(
            f"K_t = {self.calibration.spring_constant_N_per_m:g} N/m, C_t = "
            f"{self.calibration.sensitivity_m_per_V:g} m/V; configure + activate to stream"
        )

    def on_set(self, changes) -> SetParametersResult:
        """Refuse a calibration change while a run streams, or one Calibration rejects."""
        names = {c.name for c in changes} & CALIBRATION_PARAMS
        if not names:
            return SetParametersResult(successful=True)
        now = time.monotonic()
        # a run whose blocks stopped (cut by a failure, never 'last') is not streaming
        streaming = [r for r, t in self.last_block_t.items() if now - t < STALE_RUN_S]
        if streaming:
            runs = ", ".join(sorted(streaming))
            return SetParametersResult(
                successful=False,
                reason=(
                    f"deflection_sensor: {', '.join(sorted(names))} cannot change while run "
                    f"{runs} streams (it would mix two calibrations in one record); set it "
                    "between runs"
                ),
            )
        return SetParametersResult(successful=True)

    def after_set(self, changes) -> None:
        if {c.name for c in changes} & CALIBRATION_PARAMS:
            values = dict(self.p)
            values.update({c.name: c.value for c in changes if c.name in CALIBRATION_PARAMS})
            self.calibration = Calibration(**core_kwargs(Calibration, PARAMS, values))
            self.get_logger().info(
                f"calibration set: K_t = {self.calibration.spring_constant_N_per_m:g} N/m, "
                f"C_t = {self.calibration.sensitivity_m_per_V:g} m/V"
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
        cal = self.run_calibration.setdefault(msg.run_id, self.calibration)
        self.expected[msg.run_id] = msg.first_sample_index + v.size
        self.last_block_t[msg.run_id] = time.monotonic()
        if msg.last:
            self.expected.pop(msg.run_id, None)
            self.run_calibration.pop(msg.run_id, None)
            self.last_block_t.pop(msg.run_id, None)
        pub_d.publish(derived_block(msg, "deflection", "m", deflection_from_volts(v, cal)))
        pub_f.publish(derived_block(msg, "force", "N", force_from_deflection(v, cal)))


def main() -> int:
    return run_node(DeflectionSensor, num_threads=1)


if __name__ == "__main__":
    raise SystemExit(main())
