"""The z-piezo driver's link to the rig side over DDS: command blocks out, photodiode acks back.

The rig side is the ``sim_plant`` node (the simulated plant) or the ``daq_rig`` node (a DAQ
board); both answer through :mod:`nbvs_ros.nodes.rig_side`, so the driver does not know
which one it plays to.  One run at a time: :meth:`RigLink.begin_run`, then
:meth:`RigLink.write` blocks of drive volts in order, then :meth:`RigLink.finish_run`, which
waits until every sample has been played.  :attr:`RigLink.last_output_V` is what the piezo
sees now, so the driver can ramp it to 0 V.

Flow control: at most ``window_blocks`` blocks are in flight; ``write`` waits until the
rig has answered block ``i - window``.  If the rig stops answering for ``timeout_s``,
``write``/``finish_run`` raise :class:`BackendError`; if it refuses the run
(``/nbvs/rig/fault``: wrong sample rate, sample gap, watchdog, a DAQmx error), they raise at
once with its reason.
"""

from __future__ import annotations

import json
import threading
from dataclasses import dataclass

import numpy as np
from nbvs_msgs.msg import SignalBlock
from numpy.typing import NDArray
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.duration import Duration
from std_msgs.msg import String

from ..graph import BLOCK_QOS, COMMAND_QOS, EVENT_QOS, Topics
from ..msgconv import make_block
from ..waiting import wait_until
from .errors import BackendError

#: Values of the driver's ``backend`` parameter: ``sim`` is this link (the only one; the name
#: is kept for existing config files).
BACKENDS = ("sim",)


class BackendCancelled(BackendError):
    """A wait was ended by :meth:`RigLink.cancel` (the driver is stopping), not by a fault."""


@dataclass(frozen=True)
class RunInfo:
    """What the rig must know about a run: id, rate (Hz) and where the record lies."""

    run_id: str
    sample_rate_hz: float
    n_samples: int
    record_start_index: int
    record_length: int
    surface: str


class RigLink:
    """One run at a time; blocks in order; finish waits until everything was played."""

    name = "sim"

    def __init__(self, node, window_blocks: int = 8) -> None:
        self.node = node
        self.window = int(window_blocks)
        # A lifecycle node's publisher is a managed entity: the driver's activation gates it.
        make_pub = getattr(node, "create_lifecycle_publisher", node.create_publisher)
        self.pub = make_pub(SignalBlock, Topics.COMMAND, COMMAND_QOS.profile())
        # Acks in their own (exclusive, so in-order) group: the lifecycle callbacks of the
        # driver wait for a run to ramp down, and that ramp needs these acks meanwhile.
        rig_group = MutuallyExclusiveCallbackGroup()
        self.sub = node.create_subscription(
            SignalBlock,
            Topics.PHOTODIODE,
            self._on_ack,
            BLOCK_QOS.profile(),
            callback_group=rig_group,
        )
        self.fault_sub = node.create_subscription(
            String, Topics.RIG_FAULT, self._on_fault, EVENT_QOS.profile(), callback_group=rig_group
        )
        self.cond = threading.Condition()
        self.info: RunInfo | None = None
        self.fault = ""  # why the rig refused the current run (from /nbvs/rig/fault)
        self.sent_blocks = 0
        self.acked_blocks = 0
        self.acked_last = False
        self.surface_seen = ""
        self._last_V = 0.0
        self._next_index = 0
        self._cancelled = False

    @property
    def last_output_V(self) -> float:
        """The last sample handed to the rig (V).  With flow control it may still be up to
        ``window`` blocks ahead of what the piezo sees; after ``finish_run`` or a final ramp
        it is what the output settles at."""
        return self._last_V

    @property
    def enabled(self) -> bool:
        """Whether the output may be driven (the driver's lifecycle publisher is active)."""
        return bool(getattr(self.pub, "is_activated", True))

    def rig_connected(self) -> bool:
        """A rig side reads the commands and publishes the photodiode."""
        return self.pub.get_subscription_count() > 0 and self.sub.get_publisher_count() > 0

    def begin_run(self, info: RunInfo) -> None:
        wait_until(
            self.rig_connected,
            5.0,
            f"no rig side matched on {Topics.COMMAND} / {Topics.PHOTODIODE}: start one "
            "(`sim_plant`, `daq_rig` or `nbvs launch --sim`)",
            error=BackendError,
            poll_s=0.02,
        )
        with self.cond:
            self.info = info
            self.sent_blocks = self.acked_blocks = 0
            self._next_index = 0
            self._cancelled = False
            self.acked_last = False
            self.surface_seen = ""
            self.fault = ""

    def _on_ack(self, msg: SignalBlock) -> None:
        with self.cond:
            if self.info is None or msg.run_id != self.info.run_id:
                return
            self.acked_blocks = max(self.acked_blocks, msg.block_index + 1)
            self.acked_last = self.acked_last or msg.last
            self.surface_seen = msg.surface
            self.cond.notify_all()

    def _on_fault(self, msg: String) -> None:
        try:
            fault = json.loads(msg.data)
            run_id, node, why = str(fault["run_id"]), str(fault["node"]), str(fault["message"])
        except (ValueError, KeyError, TypeError):
            return  # not ours to interpret
        with self.cond:
            if self.info is None or run_id != self.info.run_id:
                return
            self.fault = f"{node} refused run {run_id}: {why}"
            self.cond.notify_all()

    def _wait(self, pred, timeout_s: float, what: str, final: bool = False) -> None:
        run = self.info.run_id if self.info else "?"

        def check() -> None:
            if self.fault:
                raise BackendError(self.fault)
            if self._cancelled and not final:
                raise BackendCancelled(f"run {run} cancelled while waiting for the rig side")

        wait_until(
            pred,
            timeout_s,
            lambda: (
                f"the rig side stopped answering: {what} not acknowledged within "
                f"{timeout_s:g} s (run {run}, {self.acked_blocks}/{self.sent_blocks} blocks "
                "acknowledged; the sim_plant or daq_rig log says why)"
            ),
            error=BackendError,
            check=check,
            cond=self.cond,
        )

    def _publish(self, samples_V: NDArray[np.float64], first_index: int, last: bool) -> None:
        info = self.info
        assert info is not None
        with self.cond:
            k = self.sent_blocks
        self.pub.publish(
            make_block(
                info.run_id,
                "command",
                "V",
                samples_V,
                first_sample_index=first_index,
                sample_rate_hz=info.sample_rate_hz,
                block_index=k,
                last=last,
                record_start_index=info.record_start_index,
                record_length=info.record_length,
                surface=info.surface,
                stamp=self.node.get_clock().now().to_msg(),
            )
        )
        with self.cond:
            self.sent_blocks = k + 1
            self._next_index = first_index + samples_V.size
        if samples_V.size:
            self._last_V = float(samples_V[-1])

    def write(
        self,
        samples_V: NDArray[np.float64],
        first_index: int,
        last: bool,
        timeout_s: float,
        final: bool = False,
    ) -> None:
        """Queue samples; block while the output is ``window`` blocks ahead of the rig.

        ``final``: the ramp that ends a stopped run - :meth:`cancel` does not abort it (only
        the timeout or a rig fault does), so a deactivation still ramps paced to 0 V."""
        if self.info is None:
            raise BackendError("write() before begin_run()")
        k = self.sent_blocks
        self._wait(
            lambda: self.acked_blocks >= k - self.window + 1,
            timeout_s,
            f"block {k - self.window}",
            final,
        )
        self._publish(samples_V, first_index, last)

    def cancel(self) -> None:
        """Make a blocked ``write``/``finish_run`` raise BackendCancelled now (driver stopping)."""
        with self.cond:
            self._cancelled = True
            self.cond.notify_all()

    def emergency_ramp(self, samples_V: NDArray[np.float64]) -> None:
        """Play a ramp to 0 V *now*, without flow control, after a run failed mid-way; does
        not block on the rig (it may be the part that failed); best effort."""
        if self.info is not None:
            self._publish(samples_V, self._next_index, True)

    def finish_run(self, timeout_s: float, final: bool = False) -> str:
        """Wait until the rig played every sample; return the surface it reported."""
        self._wait(lambda: self.acked_last, timeout_s, "the last block", final)
        return self.surface_seen

    def flush(self, timeout_s: float) -> bool:
        """Wait until the rig side (every matched reader) acknowledged the last block."""
        return bool(self.pub.wait_for_all_acked(Duration(nanoseconds=int(timeout_s * 1e9))))

    def close(self) -> None:
        """Destroy the publisher and subscriptions (the driver's cleanup)."""
        destroy = getattr(self.node, "destroy_lifecycle_publisher", self.node.destroy_publisher)
        destroy(self.pub)
        self.node.destroy_subscription(self.sub)
        self.node.destroy_subscription(self.fault_sub)
