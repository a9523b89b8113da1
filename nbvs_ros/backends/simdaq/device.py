"""The simulated board "Dev1": its tasks, channels, writes, reads and status.

One :class:`Device` holds every task (:mod:`.tasks`) and a lock; the servicer calls its
methods, which raise :class:`~.errors.DaqmxError`.  Time is advanced lazily
(:meth:`~.clock.SampleClock.advance`, see :mod:`.clock`) whenever an RPC looks at the device.

Generation (AO, one timed AO task per device at a time, like the board's single AO timing
engine): ticks pull samples from the task's buffer, the :class:`~.chain.SignalChain` turns
them into the inputs at those ticks, kept until every AI clocked by that generation has read
them.  An AI whose sample clock is ``/Dev1/ao/SampleClock`` and/or whose start trigger is
``/Dev1/ao/StartTrigger`` takes its sample k at generation tick k (it is armed until the AO
starts; started while the AO runs, its sample 0 is the next tick).

A finite AI on its own onboard clock, started while no generation runs, is a record of the
plant at rest, delivered at the task's pace.  A continuous one, or one started during a
generation, reads the pins holding still (the last photodiode value and the held ao0).  An
on-demand write to ``ao2`` (stage z) moves the plant's surface at once; a timed AO task
holding ao2 applies its last value after each chunk of ticks.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from . import constants as C
from .chain import STAGE_Z_AO, SignalChain, Wiring
from .clock import SampleClock
from .errors import DaqmxError
from .faults import FaultPlan
from .tasks import (
    BoardSpec,
    CallAbandoned,
    Channel,
    OutputBuffer,
    Task,
    Timing,
    deadline_of,
    verify,
)


class Device(SampleClock):
    """The simulated board and its tasks (thread-safe; every public method takes the lock)."""

    def __init__(
        self,
        wiring: Wiring | None = None,
        *,
        realtime: bool = False,
        faults: FaultPlan | None = None,
        stall_underflow_s: float = 1.0,
        board: BoardSpec | None = None,
        clock=time.monotonic,
    ) -> None:
        self.board = board or BoardSpec()
        self.chain = SignalChain(wiring or Wiring())
        self.realtime = realtime
        self.faults = faults or FaultPlan()
        self.stall_underflow_s = stall_underflow_s
        self.clock = clock
        self.lock = threading.RLock()
        self.cond = threading.Condition(self.lock)
        self.tasks: dict[str, Task] = {}
        self.held_V = np.zeros(self.board.n_ao)  # what each AO pin outputs now
        self.master: Task | None = None  # the running timed AO task
        self.total_ao_ticks = 0
        self.total_ai_samples = 0
        self._unnamed = 0
        self.closing = False
        #: Installed by the servicer: False once the calling client has gone (its RPC was
        #: cancelled), so a blocking read/write/wait never holds a server thread for it.
        self.call_active: Callable[[], bool] = lambda: True

    def shutdown(self) -> None:
        """The server is stopping: every blocked read, write and wait ends (CallAbandoned)."""
        with self.cond:
            self.closing = True
            self.cond.notify_all()

    # ---------------------------------------------------------------- tasks and channels
    def create_task(self, name: str, behavior: int) -> tuple[str, bool]:
        """(task name, newly created); AUTO attaches to an existing task of that name."""
        with self.lock:
            if not name:
                name = f"_unnamedTask<{self._unnamed}>"
                self._unnamed += 1
            if name in self.tasks:
                if behavior == C.INIT_NEW:
                    raise DaqmxError("DUPLICATE_TASK", f"Task Name: {name}")
                return name, False
            if behavior == C.INIT_ATTACH:
                raise DaqmxError("INVALID_TASK", f"Task Name: {name}")
            self.tasks[name] = Task(name)
            return name, True

    def task(self, name: str) -> Task:
        t = self.tasks.get(name)
        if t is None:
            raise DaqmxError("INVALID_TASK", f"Task Name: {name}")
        return t

    def clear_task(self, name: str) -> None:
        with self.lock:
            t = self.task(name)
            self._stop(t)
            del self.tasks[name]
            self.cond.notify_all()

    def physical_channels(self, spec: list[str], kind: str) -> list[tuple[int, str]]:
        """(index, canonical name) of each physical channel; unknown device/channel raise."""
        out = []
        n = self.board.n_ai if kind == "ai" else self.board.n_ao
        for part in spec:
            dev, _, ch = part.strip().partition("/")
            if dev.lower() != self.board.name.lower():
                raise DaqmxError(
                    "INVALID_DEVICE_ID",
                    f"Device Specified: {dev}",
                    f"Suggested Device(s): {self.board.name}",
                    f"Physical Channel Name: {part}",
                )
            low = ch.lower()
            if not (low.startswith(kind) and low[2:].isdigit() and int(low[2:]) < n):
                raise DaqmxError(
                    "PHYSICAL_CHAN_DOES_NOT_EXIST",
                    f"Physical Channel Name: {part}",
                    f"Valid {kind.upper()} channels: {self.board.name}/{kind}0:{n - 1}",
                    f"Device: {self.board.name}",
                )
            out.append((int(low[2:]), f"{self.board.name}/{kind}{int(low[2:])}"))
        return out

    def add_channels(
        self,
        task_name: str,
        kind: str,
        physical: list[str],
        names: list[str],
        min_V: float,
        max_V: float,
        units: int,
        terminal_config: int = C.TERM_DEFAULT,
    ) -> None:
        with self.lock:
            t = self.task(task_name)
            if t.state != "idle":
                raise DaqmxError("CAN_NOT_PERFORM_OP_WHILE_TASK_RUNNING", f"Task Name: {t.name}")
            if t.channels and t.kind != kind:
                raise DaqmxError("MULTI_CHAN_TYPES_IN_TASK", f"Task Name: {t.name}")
            phys = self.physical_channels(physical, kind)
            ranges = self.board.ai_ranges_V if kind == "ai" else self.board.ao_ranges_V
            top = max(ranges)
            prop = kind.upper()
            for value, which in ((max_V, "Max"), (min_V, "Min")):
                if not (math.isfinite(value) and -top <= value <= top):
                    raise DaqmxError(
                        "INVALID_ATTRIBUTE_VALUE",
                        f"Property: DAQmx_{prop}_{which}",
                        f"Requested Value: {value:g}",
                        f"Possible Values: {-top:g} to {top:g}",
                        f"Channel Name: {physical[0]}",
                        f"Task Name: {t.name}",
                    )
            if not min_V < max_V:
                raise DaqmxError(
                    "INVALID_ATTRIBUTE_VALUE",
                    f"Property: DAQmx_{prop}_Min",
                    f"Requested Value: {min_V:g} (must be below {prop}.Max = {max_V:g})",
                    f"Task Name: {t.name}",
                )
            if units != C.VOLTS:
                raise DaqmxError(
                    "INVALID_ATTRIBUTE_VALUE",
                    f"Property: DAQmx_{prop}_Voltage_Units",
                    f"Requested Value: {units} (the simulated device supports Volts only)",
                )
            if kind == "ai" and terminal_config not in C.TERMINAL_CONFIGS:
                raise DaqmxError(
                    "INVALID_ATTRIBUTE_VALUE",
                    "Property: DAQmx_AI_TermCfg",
                    f"Requested Value: {terminal_config}",
                )
            rng = min(r for r in ranges if r >= max(abs(min_V), abs(max_V)))
            for i, (index, name) in enumerate(phys):
                if i < len(names):
                    vname = names[i]
                elif names:
                    vname = f"{names[0]}{i}"
                else:
                    vname = name
                t.channels.append(
                    Channel(kind, index, name, vname, min_V, max_V, rng, terminal_config)
                )

    def select_channels(self, t: Task, wanted: list[str]) -> list[Channel]:
        if not wanted:
            return t.channels
        out = []
        for w in wanted:
            c = next(
                (c for c in t.channels if w.lower() in (c.name.lower(), c.physical.lower())), None
            )
            if c is None:
                raise DaqmxError("CHAN_NOT_IN_TASK", f"Channel Name: {w}", f"Task Name: {t.name}")
            out.append(c)
        return out

    # ---------------------------------------------------------------- timing and triggers
    def cfg_timing(self, task_name: str, timing: Timing) -> None:
        with self.lock:
            t = self.task(task_name)
            if t.state != "idle":
                raise DaqmxError("CAN_NOT_PERFORM_OP_WHILE_TASK_RUNNING", f"Task Name: {t.name}")
            t.timing = timing

    def cfg_start_trigger(self, task_name: str, source: str | None) -> None:
        with self.lock:
            t = self.task(task_name)
            if t.state != "idle":
                raise DaqmxError("CAN_NOT_PERFORM_OP_WHILE_TASK_RUNNING", f"Task Name: {t.name}")
            t.start_trigger = source

    # ---------------------------------------------------------------- start / stop
    def start(self, task_name: str) -> None:
        with self.lock:
            t = self.task(task_name)
            now = self.clock()
            self.advance(now)
            if t.state != "idle":
                raise DaqmxError("CAN_NOT_PERFORM_OP_WHILE_TASK_RUNNING", f"Task Name: {t.name}")
            verify(self.board, t)
            self._start(t, now)
            self.cond.notify_all()

    def stop(self, task_name: str, report: bool = True) -> None:
        """Stop; a latched error (e.g. an underflow) is raised after stopping, as DAQmx does."""
        with self.lock:
            t = self.task(task_name)
            self.advance(self.clock())
            err = t.error
            self._stop(t)
            self.cond.notify_all()
            if report and err is not None:
                raise err

    # ---------------------------------------------------------------- write / read
    def write(
        self, task_name: str, data: NDArray[np.float64], auto_start: bool, timeout_s: float
    ) -> int:
        """Write (n_chan, n) volts; returns samples per channel written."""
        deadline = deadline_of(timeout_s, self.clock())
        with self.cond:
            t = self.task(task_name)
            if t.kind != "ao":
                raise DaqmxError("WRITE_NO_OUTPUT_CHANS_IN_TASK", f"Task Name: {t.name}")
            if data.shape[0] != len(t.channels):
                raise DaqmxError(
                    "INVALID_ATTRIBUTE_VALUE",
                    f"Number of channels in the data: {data.shape[0]}; "
                    f"in the task: {len(t.channels)}",
                    f"Task Name: {t.name}",
                    samps_written=0,
                )
            for ci, c in enumerate(t.channels):
                row = data[ci]
                bad = np.flatnonzero(~((row >= c.min_V) & (row <= c.max_V)))
                if bad.size:
                    raise DaqmxError(
                        "INVALID_AO_DATA_WRITE",
                        f"Value Requested: {row[bad[0]]:g} V at sample {int(bad[0])}",
                        f"Channel Range: {c.min_V:g} V to {c.max_V:g} V",
                        f"Channel Name: {c.name}",
                        f"Task Name: {t.name}",
                        samps_written=0,
                    )
            n = data.shape[1]
            self.advance(self.clock())
            if t.error is not None:
                err = t.error
                raise DaqmxError(err.name, *str(err).split("\n")[1:], samps_written=0)
            if t.timing is None:  # on demand: the pins take the last sample now
                for ci, c in enumerate(t.channels):
                    self.held_V[c.index] = data[ci, -1]
                    if c.index == STAGE_Z_AO:
                        self.chain.set_stage_z(float(data[ci, -1]))
                # DAQmx starts an on-demand task for an auto-start write and stops it again.
                self.cond.notify_all()
                return n
            if t.buffer is None:
                t.buffer = OutputBuffer(len(t.channels))
            regen = t.regen == C.ALLOW_REGENERATION
            if t.out_buf_size == 0:
                t.out_buf_size = t.out_buf_user or max(
                    n, t.timing.samps_per_chan if t.timing.mode == C.FINITE else n
                )
            if not regen:
                while t.buffer.written + n - t.generated > t.out_buf_size:
                    now = self.clock()
                    if t.error is not None or (deadline is not None and now >= deadline):
                        raise DaqmxError(
                            "SAMPLES_CAN_NOT_YET_BE_WRITTEN",
                            "Space available in buffer: "
                            f"{t.out_buf_size - (t.buffer.written - t.generated)}",
                            f"Samples to write: {n}",
                            f"Task Name: {t.name}",
                            samps_written=0,
                        )
                    gen = t.generation
                    need = t.buffer.written + n - t.out_buf_size  # samples to be generated
                    hint = 0.05 if gen is None else gen.t0 + need / gen.rate_Hz - now
                    self._wait(deadline, now, hint)
                    self.advance(self.clock())
            t.buffer.write(np.ascontiguousarray(data, dtype=float), keep_pattern=regen)
            if auto_start and t.state == "idle":
                now = self.clock()
                verify(self.board, t)
                self._start(t, now)
            self.advance(self.clock())
            self.cond.notify_all()
            return n

    def _wait(self, deadline: float | None, now: float, hint_s: float) -> None:
        if self.closing:
            raise CallAbandoned("sim-daq is shutting down")
        if not self.call_active():
            raise CallAbandoned("the client went away")
        wait = 0.05 if deadline is None else max(0.0, min(0.05, deadline - now))
        self.cond.wait(min(wait, max(hint_s, 1e-4)) if self.realtime else wait)

    def read(
        self, task_name: str, n_req: int, timeout_s: float
    ) -> tuple[NDArray[np.float64], DaqmxError | None]:
        """(n_chan, got) volts and the error to raise after delivering them (a timeout)."""
        deadline = deadline_of(timeout_s, self.clock())
        with self.cond:
            t = self.task(task_name)
            if t.kind != "ai":
                raise DaqmxError("READ_NO_INPUT_CHANS_IN_TASK", f"Task Name: {t.name}")
            if t.state == "idle":  # DAQmx starts a task implicitly for a read
                self.start(task_name)
            while True:
                now = self.clock()
                self.advance(now)
                if t.error is not None:
                    raise t.error
                tm = t.timing
                if tm is None:  # on demand: one scan per requested sample, now
                    n = max(1, n_req)
                    return self._values(t, 0, n), None
                if tm.mode == C.FINITE:
                    n = tm.samps_per_chan - t.read_pos if n_req < 0 else n_req
                    if t.read_pos + n > tm.samps_per_chan:
                        raise DaqmxError(
                            "SAMPLES_WILL_NEVER_BE_AVAILABLE",
                            f"Requested samples: {n} from position {t.read_pos}",
                            f"Samples per channel of the acquisition: {tm.samps_per_chan}",
                            f"Task Name: {t.name}",
                            samps_read=0,
                        )
                    if n_req < 0 and t.read_all_avail:
                        n = t.acquired - t.read_pos
                else:
                    n = t.acquired - t.read_pos if n_req < 0 else n_req
                if t.source_gen is None and not self.realtime and t.state == "running":
                    t.acquired = max(t.acquired, t.read_pos + n)  # served on demand
                avail = t.acquired - t.read_pos
                if avail >= n or (deadline is not None and now >= deadline):
                    got = min(avail, n)
                    data = self._values(t, t.read_pos, got)
                    t.read_pos += got
                    self.advance(now)
                    self.cond.notify_all()
                    if got < n:
                        return data, DaqmxError(
                            "SAMPLES_NOT_YET_AVAILABLE",
                            f"Samples requested: {n}; acquired within {timeout_s:g} s: {got}",
                            f"Channel Name: {', '.join(t.chan_names())}",
                            f"Task Name: {t.name}",
                            samps_read=got,
                        )
                    return data, None
                hint = 0.05
                if self.realtime:
                    at = self._tick_time(t, t.read_pos + n)
                    hint = 0.05 if at is None else at - now
                self._wait(deadline, now, hint)

    def _values(self, t: Task, pos: int, n: int) -> NDArray[np.float64]:
        """The inputs of task ``t`` for its samples [pos, pos + n), clipped to each range."""
        out = np.zeros((len(t.channels), n))
        if t.source_gen is not None:
            vals = t.source_gen.inputs(t.tick_offset + pos, t.tick_offset + pos + n)
        elif t.record is not None:  # a finite record on the AI's own clock
            vals = t.record[:, pos : pos + n]
        else:  # not clocked by the AO: the pins hold still
            vals = np.array([[self.chain.last_photodiode_V], [self.held_V[0]]]) * np.ones(n)
        for ci, c in enumerate(t.channels):
            if c.index < 2:
                out[ci] = np.clip(vals[c.index], -c.range_V, c.range_V)
        return out

    # ---------------------------------------------------------------- status
    def is_done(self, task_name: str) -> bool:
        with self.lock:
            t = self.task(task_name)
            self.advance(self.clock())
            if t.error is not None:
                raise t.error
            return self._done(t)

    def _done(self, t: Task) -> bool:
        if t.state == "idle":
            return True
        if t.timing is None or t.timing.mode != C.FINITE:
            return False
        n = t.generated if t.kind == "ao" else t.acquired
        return n >= t.timing.samps_per_chan

    def wait_until_done(self, task_name: str, timeout_s: float) -> None:
        deadline = deadline_of(timeout_s, self.clock())
        with self.cond:
            while True:
                now = self.clock()
                if self.is_done(task_name):
                    return
                if deadline is not None and now >= deadline:
                    raise DaqmxError(
                        "WAIT_UNTIL_DONE_DOES_NOT_INDICATE_DONE",
                        f"Timeout: {timeout_s:g} s",
                        f"Task Name: {task_name}",
                    )
                self._wait(deadline, now, 0.01)

    def generated(self, t: Task) -> int:
        self.advance(self.clock())
        if t.error is not None:
            raise t.error
        return t.generated

    def available(self, t: Task) -> int:
        self.advance(self.clock())
        if t.error is not None:
            raise t.error
        return t.acquired - t.read_pos
