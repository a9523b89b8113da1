"""Run assembly from streamed blocks, with gap detection (ROS-free).

A run is a sequence of ``nbvs_msgs/SignalBlock`` with the same ``run_id``; block ``i`` carries
samples ``first_sample_index .. first_sample_index + len(data) - 1`` of the run.  The
assembler refuses gaps, overlaps and blocks after ``last`` instead of bridging them.  It
reads the block's fields by name, so a deserialized message from a bag and a live message
are assembled alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import NbvsError


class StreamError(NbvsError, RuntimeError):
    """A run's blocks are inconsistent: a gap, an overlap, a change of rate or unit."""


def block_data(msg: Any) -> NDArray[np.float64]:
    """The samples of a SignalBlock as a read-only float64 array (no copy)."""
    return np.frombuffer(msg.data, dtype=np.float64)


@dataclass
class RunAssembler:
    """Collects the blocks of one run in order; ``complete`` after the ``last`` block."""

    run_id: str
    chunks: list[NDArray[np.float64]] = field(default_factory=list)
    next_index: int = 0
    next_block: int = 0
    sample_rate_hz: float = 0.0
    unit: str = ""
    surface: str = ""
    record_start_index: int = 0
    record_length: int = 0
    complete: bool = False
    error: str = ""

    def add(self, msg: Any) -> None:
        """Append a block; on inconsistency set ``error`` and raise StreamError."""
        try:
            self._add(msg)
        except StreamError as exc:
            self.error = str(exc)
            raise

    def _add(self, msg: Any) -> None:
        if self.error:
            raise StreamError(self.error)
        if self.complete:
            # A repeat after the last block (a transient-local replay to a late or restarted
            # reader) carries nothing new: the complete record stays valid.
            return
        if msg.first_sample_index != self.next_index or msg.block_index != self.next_block:
            raise StreamError(
                f"run {self.run_id}: sample gap - expected block {self.next_block} at sample "
                f"{self.next_index}, got block {msg.block_index} at sample "
                f"{msg.first_sample_index} ({msg.signal}); {self._lost(msg)} the run is "
                "invalid, repeat it"
            )
        if self.next_block == 0:
            self.sample_rate_hz, self.unit, self.surface = msg.sample_rate_hz, msg.unit, msg.surface
            self.record_start_index = msg.record_start_index
            self.record_length = msg.record_length
        elif msg.sample_rate_hz != self.sample_rate_hz or msg.unit != self.unit:
            raise StreamError(
                f"run {self.run_id}: block {msg.block_index} changed rate/unit to "
                f"{msg.sample_rate_hz} Hz/{msg.unit!r} from {self.sample_rate_hz} Hz/"
                f"{self.unit!r}"
            )
        data = np.array(block_data(msg))
        self.chunks.append(data)
        self.next_index += data.size
        self.next_block += 1
        self.complete = bool(msg.last)

    def _lost(self, msg: Any) -> str:
        lost = int(msg.first_sample_index) - self.next_index
        return f"{lost} samples lost;" if lost > 0 else "blocks overlap or repeat;"

    @property
    def samples(self) -> NDArray[np.float64]:
        return np.concatenate(self.chunks) if self.chunks else np.zeros(0)

    def record(self) -> NDArray[np.float64]:
        """The record part (after ramp and pre-roll), checked for completeness."""
        if self.error:
            raise StreamError(self.error)
        if not self.complete:
            raise StreamError(
                f"run {self.run_id}: incomplete, {self.next_index} samples "
                f"in {self.next_block} blocks and no last block"
            )
        x = self.samples
        stop = self.record_start_index + self.record_length
        if self.record_length == 0 or stop > x.size:
            raise StreamError(
                f"run {self.run_id}: record [{self.record_start_index}, {stop}) "
                f"outside the {x.size} received samples"
            )
        return x[self.record_start_index : stop]


def split_blocks(n_samples: int, block_samples: int) -> list[tuple[int, int]]:
    """[(start, stop), ...] covering ``n_samples`` in blocks of ``block_samples``."""
    if block_samples < 1:
        raise ValueError(f"block_samples = {block_samples} must be >= 1")
    return [(i, min(i + block_samples, n_samples)) for i in range(0, n_samples, block_samples)]
