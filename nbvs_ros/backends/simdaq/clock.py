"""The simulated board's sample clocks: starting and stopping tasks, and time passing.

:class:`SampleClock` is the part of :class:`~.device.Device` that moves tasks in time (a
mixin: the device holds the state and the lock; every method here runs with the lock held).
:meth:`SampleClock.advance` brings the generation and every acquisition up to now:

* ``realtime``: a running sample clock has ticked floor((now - t0) f_s) times; samples are
  readable only once their tick has passed, written samples are consumed at f_s.
* otherwise the AO sample clock ticks as fast as the application allows: never past the
  written samples (regeneration off), never past the free space of an AI buffer it clocks,
  and, when nothing bounds it, at the wall-clock rate.  An AI can never get ahead of the
  AO samples written.  A continuous non-regenerating generation that has consumed every
  written sample for longer than ``stall_underflow_s`` (wall time) underflows, as the real
  board would have done at once.

A finite AI on its own onboard clock, started while no generation runs, is a record of the
plant at rest (:meth:`~.chain.SignalChain.record`), simulated whole at its start (at most
``MAX_RECORD_SAMPLES`` per channel; longer is refused with -200077).
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from . import constants as C
from .chain import STAGE_Z_AO, SignalChain
from .errors import DaqmxError
from .faults import FaultPlan
from .tasks import BoardSpec, Generation, Task

#: Longest record (samples per channel) of a finite AI task on its own onboard clock.
MAX_RECORD_SAMPLES = 20_000_000


class SampleClock:
    """Start, stop and time passing for the tasks of a :class:`~.device.Device`."""

    board: BoardSpec
    chain: SignalChain
    realtime: bool
    faults: FaultPlan
    stall_underflow_s: float
    clock: Callable[[], float]
    tasks: dict[str, Task]
    held_V: NDArray[np.float64]  # what each AO pin outputs now
    master: Task | None  # the running timed AO task
    total_ao_ticks: int
    total_ai_samples: int

    def _start(self, t: Task, now: float) -> None:
        t.error = None
        if t.kind == "ao":
            if t.timing is None:
                t.state = "running"
                return
            if self.master is not None:
                raise DaqmxError(
                    "RESOURCE_ALREADY_RESERVED",
                    f"Resource: the AO sample clock of {self.board.name}, used by task "
                    f"{self.master.name}",
                    f"Task Name: {t.name}",
                )
            buf = t.buffer
            if buf is None or buf.written == 0:
                raise DaqmxError("OUTPUT_BUFFER_EMPTY", f"Task Name: {t.name}")
            gen = Generation(t.timing.rate_Hz, now)
            t.generation, t.generated, t.starved_since = gen, 0, None
            t.state = "running"
            self.master = t
            self.chain.begin(gen.rate_Hz, (float(self.held_V[0]), float(self.held_V[1])))
            for ai in self.tasks.values():
                if ai.state == "armed":
                    self._bind(ai, gen, 0)
            return
        # AI
        t.acquired = t.read_pos = 0
        t.stalled = False
        t.source_gen = None
        t.t0 = now
        if t.timing is not None and t.slaved_to_ao(self.board.name):
            m = self.master
            if m is not None and m.generation is not None and m.generation.running:
                if t.start_trigger is not None:
                    # the start trigger already fired: real hardware would wait for ever
                    t.state = "armed"
                    return
                self._bind(t, m.generation, m.generation.ticks)
            else:
                t.state = "armed"
                return
        elif t.timing is not None and t.timing.mode == C.FINITE and not self._generating():
            self._record(t)
        t.state = "running"

    def _generating(self) -> bool:
        m = self.master
        return m is not None and m.generation is not None and m.generation.running

    def _record(self, t: Task) -> None:
        """Simulate the whole record of a finite AI on its own clock (the plant at rest)."""
        assert t.timing is not None
        n = t.timing.samps_per_chan
        if n > MAX_RECORD_SAMPLES:
            raise DaqmxError(
                "INVALID_ATTRIBUTE_VALUE",
                "Property: DAQmx_SampQuant_SampPerChan",
                f"Requested Value: {n}",
                f"The simulated device records at most {MAX_RECORD_SAMPLES} samples per "
                "channel in a finite AI task on its own clock; read in several tasks",
                f"Task Name: {t.name}",
            )
        held = (float(self.held_V[0]), float(self.held_V[1]))
        ai0, ai1, _ = self.chain.record(t.timing.rate_Hz, n, held)
        t.record = np.vstack([ai0, ai1])

    def _bind(self, ai: Task, gen: Generation, offset: int) -> None:
        ai.source_gen, ai.tick_offset, ai.state = gen, offset, "running"

    def _stop(self, t: Task) -> None:
        if t is self.master:
            self.master = None
            if t.generation is not None:
                t.generation.running = False
        if t.kind == "ao" and t.timing is not None:
            t.buffer = None  # the buffer is written again before the next start
            t.out_buf_size = 0
        t.state = "idle"
        t.error = None
        t.source_gen = None
        t.record = None

    # ---------------------------------------------------------------- time passing
    def advance(self, now: float | None = None) -> None:
        """Bring the generation and every acquisition up to ``now`` (lock held by caller)."""
        now = self.clock() if now is None else now
        m = self.master
        if m is not None and m.state == "running" and m.error is None:
            self._generate(m, now)
        for t in self.tasks.values():
            if t.kind == "ai" and t.state == "running" and t.timing is not None and t.error is None:
                self._acquire(t, now)
        if m is not None and m.generation is not None:
            readers = [
                t.tick_offset + t.read_pos
                for t in self.tasks.values()
                if t.source_gen is m.generation and t.state == "running"
            ]
            m.generation.trim(min(readers, default=m.generation.ticks))

    def _generate(self, m: Task, now: float) -> None:
        assert m.timing is not None and m.generation is not None and m.buffer is not None
        gen, tm, buf = m.generation, m.timing, m.buffer
        regen = m.regen == C.ALLOW_REGENERATION
        wall = int(math.floor((now - gen.t0) * tm.rate_Hz + 1e-9))
        if self.realtime:
            target = wall
        else:
            bounds = [] if regen else [buf.written]
            for ai in self.tasks.values():
                if ai.source_gen is gen and ai.state == "running":
                    bounds.append(ai.tick_offset + ai.read_pos + ai.input_buf_size())
            target = min(bounds) if bounds else wall
        if tm.mode == C.FINITE:
            target = min(target, tm.samps_per_chan)
        underflow = False
        if not regen and target > buf.written:
            target, underflow = buf.written, True
        fault_at = self.faults.pending("underflow")
        if fault_at is not None and self.total_ao_ticks + (target - m.generated) >= fault_at:
            target = max(m.generated, fault_at - self.total_ao_ticks)
            underflow = True
            self.faults.fire("underflow")
        n = target - m.generated
        if n > 0:
            self._exit_if_due(n)
            x = buf.take(n, regen)
            ao = np.repeat(self.held_V[:, None], n, axis=1)
            for ci, c in enumerate(m.channels):
                ao[c.index] = x[ci]
            ai0, ai1 = self.chain.feed(ao[0], ao[1])
            gen.append(np.vstack([ai0, ai1]))
            self.held_V = ao[:, -1].copy()
            if any(c.index == STAGE_Z_AO for c in m.channels):
                self.chain.set_stage_z(float(self.held_V[STAGE_Z_AO]))
            m.generated = target
            self.total_ao_ticks += n
        if underflow:
            m.error = DaqmxError(
                "GEN_STOPPED_TO_PREVENT_REGEN_OF_OLD_SAMPLES",
                f"Samples generated: {m.generated}; samples written: {buf.written}",
                f"Task Name: {m.name}",
            )
            gen.running = False
            return
        if (
            not self.realtime
            and not regen
            and tm.mode == C.CONTINUOUS
            and m.generated == buf.written
        ):
            if m.starved_since is None:
                m.starved_since = now
            elif now - m.starved_since > self.stall_underflow_s:
                m.error = DaqmxError(
                    "GEN_STOPPED_TO_PREVENT_REGEN_OF_OLD_SAMPLES",
                    f"No samples were written for {now - m.starved_since:.2f} s after the "
                    f"buffer ran empty (stall limit {self.stall_underflow_s:g} s)",
                    f"Task Name: {m.name}",
                )
                gen.running = False
        else:
            m.starved_since = None
        if tm.mode == C.FINITE and m.generated >= tm.samps_per_chan:
            gen.running = False

    def _exit_if_due(self, n: int) -> None:
        at = self.faults.pending("exit")
        if at is not None and self.total_ao_ticks + n >= at:
            sys.stderr.write(f"sim-daq: exiting after {at} AO samples (fault exit@{at})\n")
            sys.stderr.flush()
            os._exit(3)

    def _acquire(self, t: Task, now: float) -> None:
        assert t.timing is not None
        tm = t.timing
        if t.source_gen is not None:
            target = t.source_gen.ticks - t.tick_offset
        elif self.realtime:
            target = int(math.floor((now - t.t0) * tm.rate_Hz + 1e-9))
        else:
            target = t.acquired  # an unclocked AI is served on demand (see read)
        if tm.mode == C.FINITE:
            target = min(target, tm.samps_per_chan)
        if t.stalled:
            target = t.acquired
        n = target - t.acquired
        for kind in ("read-timeout", "overflow"):
            at = self.faults.pending(kind)
            if n > 0 and at is not None and self.total_ai_samples + n >= at:
                n = at - self.total_ai_samples
                self.faults.fire(kind)
                if kind == "read-timeout":
                    t.stalled = True
                else:
                    t.error = self._overflow(t)
        if n > 0:
            buf = t.input_buf_size()
            if t.acquired + n - t.read_pos > buf and t.error is None:
                n = max(0, buf - (t.acquired - t.read_pos))
                t.error = self._overflow(t)
            t.acquired += n
            self.total_ai_samples += n

    @staticmethod
    def _overflow(t: Task) -> DaqmxError:
        return DaqmxError(
            "SAMPLES_NO_LONGER_AVAILABLE",
            f"Input buffer size: {t.input_buf_size()} samples per channel",
            f"Task Name: {t.name}",
            samps_read=0,
        )

    def _tick_time(self, t: Task, acquired: int) -> float | None:
        """Wall time at which an AI will have acquired ``acquired`` samples (realtime)."""
        gen = t.source_gen
        if gen is not None and gen.running:
            return gen.t0 + (t.tick_offset + acquired) / gen.rate_Hz
        if gen is None and t.timing is not None and t.state == "running":
            return t.t0 + acquired / t.timing.rate_Hz
        return None
