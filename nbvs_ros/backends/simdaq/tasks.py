"""The simulated board's data: its spec, the tasks, their channels, timing and buffers.

:class:`BoardSpec` is the board; a :class:`Task` holds its channels, timing, trigger and
either an AO :class:`OutputBuffer` (with the :class:`Generation` it drives) or the AI read
state.  :func:`verify` makes the checks DAQmx makes when a task is committed.  No clock and
no lock here: :class:`~.device.Device` owns the tasks, :mod:`.clock` moves them in time.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from . import constants as C
from .errors import DaqmxError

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


class CallAbandoned(Exception):
    """A blocking call ended because the server stops or its client has gone."""


def deadline_of(timeout_s: float, now: float) -> float | None:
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


def verify(b: BoardSpec, t: Task) -> None:
    """The checks DAQmx makes when a task is committed (at start)."""
    if not t.channels:
        raise DaqmxError("CAN_NOT_PERFORM_OP_WHEN_NO_CHANS_IN_TASK", f"Task Name: {t.name}")
    if t.timing is None:
        return
    tm, n = t.timing, len(t.channels)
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
                "The simulated device supports /Dev1/ao/StartTrigger as the start trigger of AI",
                f"Task Name: {t.name}",
            )
