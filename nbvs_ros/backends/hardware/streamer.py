"""The streaming protocol of one run on the rig's DAQ, ROS-free (the daq_rig node feeds it).

AO stays ``prefill_blocks`` blocks ahead of AI on one sample clock
(:class:`~.nidaqmx_io.RunStream`); see :class:`BlockStreamer`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import BackendError
from .faults import DaqFault
from .nidaqmx_io import DaqTransport, RunStream


class BlockStreamer:
    """The streaming protocol of one run at a time, ROS-free (the daq_rig node feeds it).

    ``begin`` opens the tasks; ``feed(ao_V, tag, last)`` writes each command block as it
    arrives: the first ``prefill_blocks`` blocks (or the whole run if shorter) are written
    before the tasks start; after the start, every new block written is followed by a read
    of the oldest unread block, so AO stays ``prefill_blocks`` blocks ahead of AI; at the
    ``last`` block a tail holding the last value is appended (the stop lands inside it, not
    in an underflow), every remaining block is read, the tasks are stopped and cleared, and
    AO is ramped to 0 V if the run did not end there.  ``feed`` returns the ``(tag, ai_V)``
    pairs read, in order: AI blocks have the sizes of their command blocks.
    """

    def __init__(
        self, transport: DaqTransport, prefill_blocks: int, ramp_s: float, tail_s: float = 0.2
    ) -> None:
        self.t = transport
        self.cfg = transport.cfg
        self.prefill = int(prefill_blocks)
        self.ramp_s = float(ramp_s)
        self.tail_s = float(tail_s)
        self.stream: RunStream | None = None
        self.pending: list[tuple[Any, int]] = []  # (tag, samples) written, not yet read
        self.recent: list[tuple[int, NDArray[np.float64]]] = []  # (first index, AO V) written
        self.last_V = 0.0  # the last AO sample written
        self.warnings: list[str] = []

    @property
    def active(self) -> bool:
        return self.stream is not None

    def begin(self) -> None:
        """Open the tasks of a new run (a run still open is aborted first)."""
        if self.stream is not None:
            self.abort()
        self.pending, self.recent, self.warnings = [], [], []
        self.stream = self.t.open_run()

    def _check_buffer(self, n: int) -> None:
        need = (self.prefill + 2) * n + self._tail_samples()
        if need > self.cfg.output_buffer_samples:
            raise self.t.fault(
                "NO_MORE_SPACE",
                self.cfg.ao_channel,
                f"{self.prefill} prefill blocks of {n} samples plus the stop tail need "
                f"{need} samples of AO buffer, output_buffer_samples is "
                f"{self.cfg.output_buffer_samples}",
            )

    def _tail_samples(self) -> int:
        return max(16, int(round(self.tail_s * self.cfg.sample_rate_Hz)))

    def feed(self, ao_V: NDArray[np.float64], tag: Any, last: bool) -> list[tuple[Any, Any]]:
        s = self.stream
        if s is None:
            raise BackendError("feed() without begin()")
        if s.written == 0:
            self._check_buffer(int(ao_V.size))
        first = s.written
        s.write(ao_V)
        if ao_V.size:
            self.last_V = float(ao_V[-1])
            self.recent = [*self.recent[-(self.prefill + 2) :], (first, np.asarray(ao_V))]
        self.pending.append((tag, int(ao_V.size)))
        out: list[tuple[Any, Any]] = []
        if last:
            s.write(np.full(self._tail_samples(), self.last_V))
        if not s.started and (last or len(self.pending) >= self.prefill):
            s.start()
        if s.started:
            keep = 0 if last else self.prefill
            while len(self.pending) > keep:
                tag0, n = self.pending.pop(0)
                out.append((tag0, s.read_block(n)))
        if last:
            self._finish()
        return out

    def _finish(self) -> None:
        s, self.stream = self.stream, None
        assert s is not None
        try:
            s.stop()
        except DaqFault as f:  # every sample was acquired already: the run stands
            self.warnings.append(f"stopping after the last sample: {f}")
        finally:
            s.close()
        if abs(self.last_V) > 1e-9:
            try:
                self.t.ramp_to_zero(self.last_V, self.ramp_s)
                self.warnings.append(f"the run ended at {self.last_V:.6g} V: AO ramped to 0 V")
            except DaqFault as f:
                self.warnings.append(f"the run ended at {self.last_V:.6g} V, ramp failed: {f}")
        self.last_V = 0.0

    def held_V(self, generated: int | None) -> float:
        """The AO value after ``generated`` samples (the last one written if unknown)."""
        if generated is not None and generated > 0:
            for first, block in reversed(self.recent):
                if first < generated <= first + block.size:
                    return float(block[generated - first - 1])
        return self.last_V

    def abort(self) -> str:
        """Stop mid-run (errors ignored), clear the tasks and try to ramp AO to 0 V from the
        value it holds; returns '' or why the ramp failed."""
        s, self.stream = self.stream, None
        if s is None:
            return ""
        generated = None
        try:
            generated = s.generated()
        except DaqFault:
            pass
        try:
            s.stop()
        except DaqFault:
            pass
        s.close()
        from_V = self.held_V(generated)
        self.pending, self.recent, self.last_V = [], [], 0.0
        try:
            self.t.ramp_to_zero(from_V, self.ramp_s)
        except DaqFault as f:
            return f"ramp from {from_V:.3g} V to 0 V failed: {f}"
        return ""
