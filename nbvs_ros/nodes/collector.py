"""RunCollector: assembles runs from a block topic (rclpy side of :mod:`nbvs_ros.stream`)."""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable

from nbvs_msgs.msg import SignalBlock

from ..graph import BLOCK_QOS
from ..stream import RunAssembler, StreamError
from ..waiting import wait_until


class RunCollector:
    """Assembles runs from a block topic; thread-safe waits for a run to complete.

    ``keep`` bounds the memory: the oldest completed runs are dropped beyond it.  With
    ``only_expected`` set, blocks of runs nobody ``expect``-ed are ignored.  The callback group
    must be mutually exclusive (the default): a reentrant group would hand consecutive blocks
    to different executor threads and reorder them.
    """

    def __init__(
        self, node, topic: str, keep: int = 16, only_expected: bool = False, callback_group=None
    ) -> None:
        self.keep = keep
        self.only_expected = only_expected
        self.runs: OrderedDict[str, RunAssembler] = OrderedDict()
        self.evicted: list[str] = []  # ids dropped to respect ``keep`` (for error messages)
        self.cond = threading.Condition()
        self.topic = topic
        self.sub = node.create_subscription(
            SignalBlock, topic, self._on_block, BLOCK_QOS.profile(), callback_group=callback_group
        )

    def expect(self, run_id: str) -> None:
        with self.cond:
            self.runs[run_id] = RunAssembler(run_id)
            self._trim()

    def _trim(self) -> None:
        while len(self.runs) > self.keep:
            old, _ = self.runs.popitem(last=False)
            self.evicted.append(old)
            del self.evicted[:-100]

    def _on_block(self, msg: SignalBlock) -> None:
        with self.cond:
            asm = self.runs.get(msg.run_id)
            if asm is not None and asm.complete and msg.block_index == 0 and not self.only_expected:
                asm = None  # the same run id played again: the new run replaces the old one
            if asm is None:
                if self.only_expected:
                    return
                asm = self.runs[msg.run_id] = RunAssembler(msg.run_id)
                self._trim()
            try:
                asm.add(msg)
            except StreamError:
                pass  # kept in asm.error; the waiter reports it
            self.cond.notify_all()

    def get(self, run_id: str) -> RunAssembler | None:
        with self.cond:
            return self.runs.get(run_id)

    def wait(
        self, run_id: str, timeout_s: float, abort: Callable[[], bool] | None = None
    ) -> RunAssembler:
        """Block until ``run_id`` is complete (or failed); StreamError on timeout or abort()."""

        def check() -> None:
            if abort is not None and abort():
                raise StreamError(f"run {run_id}: stopped waiting (shutting down)")

        def done() -> RunAssembler | None:
            asm = self.runs.get(run_id)
            if asm is not None and asm.error:
                raise StreamError(asm.error)
            return asm if asm is not None and asm.complete else None

        def late() -> str:
            asm = self.runs.get(run_id)
            got = asm.next_index if asm is not None else 0
            return (
                f"run {run_id}: {self.topic} incomplete after {timeout_s:g} s "
                f"({got} samples received)"
            )

        return wait_until(done, timeout_s, late, error=StreamError, check=check, cond=self.cond)
