"""The simulated board "Dev1": channels, ranges, tasks, timing, buffers, clocks and triggers.

One :class:`Device` holds every task and a lock; the servicer calls its methods, which raise
:class:`~.errors.DaqmxError`.  Time is advanced lazily (:meth:`Device.advance`) whenever an
RPC looks at the device:

* ``realtime``: a running sample clock has ticked floor((now - t0) f_s) times; samples are
  readable only once their tick has passed, written samples are consumed at f_s.
* otherwise the AO sample clock ticks as fast as the application allows: never past the
  written samples (regeneration off), never past the free space of an AI buffer it clocks,
  and, when nothing bounds it, at the wall-clock rate.  An AI can never get ahead of the
  AO samples written.  A continuous non-regenerating generation that has consumed every
  written sample for longer than ``stall_underflow_s`` (wall time) underflows, as the real
  board would have done at once.

Generation (AO, one timed AO task per device at a time, like the board's single AO timing
engine): ticks pull samples from the task's buffer, the :class:`~.chain.SignalChain` turns
them into the inputs at those ticks, kept until every AI clocked by that generation has read
them.  An AI whose sample clock is ``/Dev1/ao/SampleClock`` and/or whose start trigger is
``/Dev1/ao/StartTrigger`` takes its sample k at generation tick k (it is armed until the AO
starts; started while the AO runs, its sample 0 is the next tick).

A finite AI on its own onboard clock, started while no generation runs, is a record of the
plant at rest (:meth:`~.chain.SignalChain.record`), simulated whole at its start (at most
``MAX_RECORD_SAMPLES`` per channel; longer is refused with -200077) and delivered at the
task's pace.  A continuous one, or one started during a generation, reads the pins holding
still (the last photodiode value and the held ao0).  An on-demand write to ``ao2`` (stage
z) moves the plant's surface at once; a timed AO task holding ao2 applies its last value
after each chunk of ticks.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from . import constants as C
from .chain import STAGE_Z_AO, SignalChain, Wiring
from .errors import DaqmxError
from .faults import FaultPlan

#: Longest record (samples per channel) of a finite AI task on its own onboard clock.
MAX_RECORD_SAMPLES = 20_000_000

# -- the board --------------------------------------------------------------------------------


@dataclass(frozen=True)
class BoardSpec:
    """The simulated board (a PCIe-6363-like X Series device)."""

    name: str = "Dev1"
    product_type: str = "PCIe-6363"
    n_ai: int = 16
    n_ao: int = 4
    ai_ranges_V: tuple[float, ...] = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0)
    ao_ranges_V: tuple[float, ...] = (5.0, 10.0)
    ai_max_single_rate_Hz: float = 2.0e6
    ai_max_multi_rate_Hz: float = 1.0e6  # aggregate over the channels of a task
    ao_max_rate_Hz: float = 2.86e6


def terminal(name: str) -> str:
    """Canonical terminal name: lower case, no leading slash (DAQmx names are case-blind)."""
    return name.strip().lstrip("/").lower()


@dataclass
class Channel:
    """A virtual channel of a task (``name``) on a physical channel (``physical``)."""

    kind: str  # "ai" | "ao"
    index: int  # aiN / aoN
    physical: str  # "Dev1/ao0"
    name: str
    min_V: float
    max_V: float
    range_V: float  # the board range in use (smallest one holding [min_V, max_V])
    terminal_config: int = C.TERM_DEFAULT


@dataclass
class Timing:
    rate_Hz: float
    source: str  # as given ("" = onboard clock)
    mode: int  # C.FINITE | C.CONTINUOUS
    samps_per_chan: int
    active_edge: int = C.RISING


# -- buffers and generations -----------------------------------------------------------------


class OutputBuffer:
    """Samples written to an AO task (channel-major chunks), consumed in order by the clock.

    With regeneration allowed the samples written so far repeat cyclically.
    """

    def __init__(self, n_chan: int) -> None:
        self.n_chan = n_chan
        self.written = 0  # samples per channel written since the task started (or before)
        self.taken = 0  # samples per channel consumed by the sample clock
        self._chunks: deque[NDArray[np.float64]] = deque()
        self._pattern: list[NDArray[np.float64]] = []  # every write, for regeneration

    def write(self, data: NDArray[np.float64], keep_pattern: bool) -> None:
        self._chunks.append(data)
        if keep_pattern:
            self._pattern.append(data)
        self.written += data.shape[1]

    def take(self, n: int, regen: bool) -> NDArray[np.float64]:
        """The next ``n`` samples per channel (shape (n_chan, n))."""
        if regen:
            pat = np.concatenate(self._pattern, axis=1)
            idx = (self.taken + np.arange(n)) % pat.shape[1]
            self.taken += n
            return pat[:, idx]
        out = np.empty((self.n_chan, n))
        got = 0
        while got < n:
            c = self._chunks[0]
            k = min(n - got, c.shape[1])
            out[:, got : got + k] = c[:, :k]
            if k == c.shape[1]:
                self._chunks.popleft()
            else:
                self._chunks[0] = c[:, k:]
            got += k
        self.taken += n
        return out


class Generation:
    """One run of the AO sample clock: its ticks and the inputs (ai0, ai1) at those ticks."""

    def __init__(self, rate_Hz: float, t0: float) -> None:
        self.rate_Hz = rate_Hz
        self.t0 = t0
        self.ticks = 0
        self.running = True
        self._chunks: deque[tuple[int, NDArray[np.float64]]] = deque()  # (first tick, (2, n))

    def append(self, inputs: NDArray[np.float64]) -> None:
        self._chunks.append((self.ticks, inputs))
        self.ticks += inputs.shape[1]

    def inputs(self, a: int, b: int) -> NDArray[np.float64]:
        """(ai0, ai1) at ticks [a, b), shape (2, b - a)."""
        out = np.empty((2, b - a))
        for start, arr in self._chunks:
            end = start + arr.shape[1]
            lo, hi = max(a, start), min(b, end)
            if lo < hi:
                out[:, lo - a : hi - a] = arr[:, lo - start : hi - start]
        return out

    def trim(self, keep_from: int) -> None:
        while self._chunks and self._chunks[0][0] + self._chunks[0][1].shape[1] <= keep_from:
            self._chunks.popleft()


# -- tasks -----------------------------------------------------------------------------------


@dataclass
class Task:
    name: str
    channels: list[Channel] = field(default_factory=list)
    timing: Timing | None = None
    start_trigger: str | None = None
    regen: int = C.ALLOW_REGENERATION
    in_buf_user: int | None = None
    out_buf_user: int | None = None
    read_all_avail: bool = False
    extra: dict[int, object] = field(default_factory=dict)  # attributes stored, not modelled
    state: str = "idle"  # idle | armed | running
    error: DaqmxError | None = None  # latched until the task stops
    # AO
    buffer: OutputBuffer | None = None
    out_buf_size: int = 0  # allocated output buffer (samples per channel)
    generation: Generation | None = None
    generated: int = 0
    starved_since: float | None = None
    # AI
    t0: float = 0.0
    source_gen: Generation | None = None  # the generation clocking this AI
    tick_offset: int = 0
    acquired: int = 0
    read_pos: int = 0
    stalled: bool = False
    #: (ai0, ai1) of a finite AI on its own clock, simulated at its start (SignalChain.record)
    record: NDArray[np.float64] | None = None

    @property
    def kind(self) -> str | None:
        return self.channels[0].kind if self.channels else None

    @property
    def timed(self) -> bool:
        return self.timing is not None

    def chan_names(self) -> list[str]:
        return [c.name for c in self.channels]

    def input_buf_size(self) -> int:
        """DAQmx's input buffer: set, else finite = samps_per_chan, continuous by rate."""
        if self.in_buf_user is not None:
            return self.in_buf_user
        if self.timing is None:
            return 0
        if self.timing.mode == C.FINITE:
            return self.timing.samps_per_chan
        r = self.timing.rate_Hz
        default = (
            1000 if r <= 100 else 10_000 if r <= 10_000 else 100_000 if r <= 1e6 else 1_000_000
        )
        return max(default, self.timing.samps_per_chan)

    def slaved_to_ao(self, device: str) -> bool:
        if self.timing is None:
            return False
        clk = terminal(self.timing.source) in (f"{device.lower()}/ao/sampleclock", "ao/sampleclock")
        trig = self.start_trigger is not None and terminal(self.start_trigger) in (
            f"{device.lower()}/ao/starttrigger",
            "ao/starttrigger",
        )
        return clk or trig


# -- the device ------------------------------------------------------------------------------


class CallAbandoned(Exception):
    """A blocking call ended because the server stops or its client has gone."""


def _deadline(timeout_s: float, now: float) -> float | None:
    """The deadline of a DAQmx timeout (s): -1 (WAIT_INFINITELY) = none; NaN, inf or another
    negative value is refused (-200077), as a NaN would otherwise wait for ever."""
    if timeout_s == -1.0:
        return None
    if not math.isfinite(timeout_s) or timeout_s < 0:
        raise DaqmxError(
            "INVALID_ATTRIBUTE_VALUE",
            f"Property: timeout; Requested value: {timeout_s!r}",
            "Possible values: a finite number of seconds >= 0, or -1 (wait infinitely)",
        )
    return now + timeout_s


class Device:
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

    def _verify(self, t: Task) -> None:
        """The checks DAQmx makes when a task is committed (at start)."""
        if not t.channels:
            raise DaqmxError("CAN_NOT_PERFORM_OP_WHEN_NO_CHANS_IN_TASK", f"Task Name: {t.name}")
        if t.timing is None:
            return
        b, tm, n = self.board, t.timing, len(t.channels)
        top = (
            b.ao_max_rate_Hz
            if t.kind == "ao"
            else (b.ai_max_single_rate_Hz if n == 1 else b.ai_max_multi_rate_Hz / n)
        )
        if not (math.isfinite(tm.rate_Hz) and 0 < tm.rate_Hz <= top):
            raise DaqmxError(
                "INVALID_ATTRIBUTE_VALUE",
                "Property: DAQmx_SampClk_Rate",
                f"Requested Value: {tm.rate_Hz:g}",
                f"Possible Values: 0 to {top:g}",
                f"Task Name: {t.name}",
            )
        if tm.mode not in (C.FINITE, C.CONTINUOUS):
            raise DaqmxError(
                "INVALID_ATTRIBUTE_VALUE", "Property: DAQmx_SampQuant_SampMode",
                f"Requested Value: {tm.mode}", f"Task Name: {t.name}",
            )  # fmt: skip
        if tm.mode == C.FINITE and tm.samps_per_chan < 1:
            raise DaqmxError(
                "INVALID_ATTRIBUTE_VALUE", "Property: DAQmx_SampQuant_SampPerChan",
                f"Requested Value: {tm.samps_per_chan}", f"Task Name: {t.name}",
            )  # fmt: skip
        src = terminal(tm.source)
        dev = b.name.lower()
        ok_src = ("", "onboardclock") + (
            (f"{dev}/ao/sampleclock", "ao/sampleclock") if t.kind == "ai" else ()
        )
        if src not in ok_src:
            raise DaqmxError(
                "INVALID_ROUTING_SOURCE_TERMINAL_NAME_ROUTING",
                "Property: DAQmx_SampClk_Src",
                f"Source Terminal: {tm.source}",
                "The simulated device routes /Dev1/ao/SampleClock to AI only; "
                "AO uses its onboard clock",
                f"Task Name: {t.name}",
            )
        if t.start_trigger is not None:
            ok_trig = (f"{dev}/ao/starttrigger", "ao/starttrigger") if t.kind == "ai" else ()
            if terminal(t.start_trigger) not in ok_trig:
                raise DaqmxError(
                    "INVALID_ROUTING_SOURCE_TERMINAL_NAME_ROUTING",
                    "Property: DAQmx_DigEdge_StartTrig_Src",
                    f"Source Terminal: {t.start_trigger}",
                    "The simulated device supports /Dev1/ao/StartTrigger as the start "
                    "trigger of AI",
                    f"Task Name: {t.name}",
                )

    # ---------------------------------------------------------------- start / stop
    def start(self, task_name: str) -> None:
        with self.lock:
            t = self.task(task_name)
            now = self.clock()
            self.advance(now)
            if t.state != "idle":
                raise DaqmxError("CAN_NOT_PERFORM_OP_WHILE_TASK_RUNNING", f"Task Name: {t.name}")
            self._verify(t)
            self._start(t, now)
            self.cond.notify_all()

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

    # ---------------------------------------------------------------- the clock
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
            import os
            import sys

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

    # ---------------------------------------------------------------- write / read
    def write(
        self, task_name: str, data: NDArray[np.float64], auto_start: bool, timeout_s: float
    ) -> int:
        """Write (n_chan, n) volts; returns samples per channel written."""
        deadline = _deadline(timeout_s, self.clock())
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
                self._verify(t)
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
        deadline = _deadline(timeout_s, self.clock())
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
        deadline = _deadline(timeout_s, self.clock())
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
