"""Streaming blocks: QoS, topic names, SignalBlock <-> numpy, and run assembly with gap checks.

A run is a sequence of ``nbvs_msgs/SignalBlock`` with the same ``run_id``; block ``i`` carries
samples ``first_sample_index .. first_sample_index + len(data) - 1`` of the run.  The
assembler refuses gaps, overlaps and blocks after ``last`` instead of bridging them.
"""

from __future__ import annotations

import array
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Measured blocks: reliable, a deep history (500 blocks = 50 s at 5 000 samples/block,
#: 50 kHz) and transient-local durability.  Volatile keep-all loses the first blocks of a run
#: whenever a subscriber matches a few hundred ms late (DDS discovery is per participant pair,
#: and the graph the session sees is not the match state inside the other nodes):
#: transient-local hands a late reader what it missed.  Keep-all cannot be combined with it
#: (unbounded history), and 500 blocks of lag would need a reader stalled for ~50 s of data.
#: A reader that (re)starts late also receives older runs' blocks: consumers select runs by id.
BLOCK_QOS = QoSProfile(
    depth=500,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: Piezo commands: the same QoS (a volatile command stream lost the first blocks of a run
#: when the plant matched the driver late).  The history would hand a rig node that
#: (re)starts late the previous runs' commands: the rig side ignores blocks stamped before it
#: started (see sim_plant), so old commands are never played.
COMMAND_QOS = BLOCK_QOS
#: Latched state (current trajectory, last result): late joiners get the last message.
LATCHED_QOS = QoSProfile(
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: Per-iteration reports and other events: reliable, generous depth.
EVENT_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.RELIABLE)


class Topics:
    """Every topic, service and action name of the graph (all under /nbvs)."""

    TRAJECTORY = "/nbvs/trajectory"                  # Waveform (N), latched
    COMMAND = "/nbvs/piezo/command"                  # SignalBlock (V): driver -> backend
    PHOTODIODE = "/nbvs/raw/photodiode"              # SignalBlock (V): rig/sim -> sensor
    DEFLECTION = "/nbvs/deflection"                  # SignalBlock (m)
    FORCE = "/nbvs/force"                            # SignalBlock (N)
    ITERATION = "/nbvs/miic/iteration"               # IterationReport
    LEARNED_INPUT = "/nbvs/miic/learned_input"       # Waveform (V), latched
    SPECTRUM = "/nbvs/compliance/spectrum"           # ComplianceSpectrum, latched
    PRONY = "/nbvs/compliance/prony"                 # PronySeries, latched
    RIG = "/nbvs/rig_parameters"                     # RigParameters, latched
    SESSION = "/nbvs/session"                        # std_msgs/String JSON events
    RECORDER_STATUS = "/nbvs/recorder/status"        # std_msgs/String JSON, latched
    GENERATE_TRAJECTORY = "/nbvs/generate_trajectory"  # srv GenerateTrajectory
    GET_TRAJECTORY = "/nbvs/get_trajectory"          # srv GetTrajectory
    SELECT_SURFACE = "/nbvs/select_surface"          # srv SelectSurface
    ESTIMATE = "/nbvs/estimate_compliance"           # srv EstimateCompliance
    EXECUTE = "/nbvs/execute_waveform"               # action ExecuteWaveform
    LEARN = "/nbvs/learn_trajectory"                 # action LearnTrajectory


#: Message type and QoS of every graph topic (the recorder subscribes to these at start-up).
TOPIC_TYPES = {
    Topics.TRAJECTORY: ("nbvs_msgs/msg/Waveform", LATCHED_QOS),
    Topics.COMMAND: ("nbvs_msgs/msg/SignalBlock", COMMAND_QOS),
    Topics.PHOTODIODE: ("nbvs_msgs/msg/SignalBlock", BLOCK_QOS),
    Topics.DEFLECTION: ("nbvs_msgs/msg/SignalBlock", BLOCK_QOS),
    Topics.FORCE: ("nbvs_msgs/msg/SignalBlock", BLOCK_QOS),
    Topics.ITERATION: ("nbvs_msgs/msg/IterationReport", EVENT_QOS),
    Topics.LEARNED_INPUT: ("nbvs_msgs/msg/Waveform", LATCHED_QOS),
    Topics.SPECTRUM: ("nbvs_msgs/msg/ComplianceSpectrum", LATCHED_QOS),
    Topics.PRONY: ("nbvs_msgs/msg/PronySeries", LATCHED_QOS),
    Topics.RIG: ("nbvs_msgs/msg/RigParameters", LATCHED_QOS),
    Topics.SESSION: ("std_msgs/msg/String", EVENT_QOS),
}


def to_float_array(x: NDArray[np.float64]) -> array.array:
    """float64 samples as the array.array rclpy assigns without a per-element copy loop."""
    return array.array("d", np.ascontiguousarray(x, dtype=np.float64).tobytes())


def make_block(run_id: str, signal: str, unit: str, data: NDArray[np.float64], *,
               first_sample_index: int, sample_rate_hz: float, block_index: int, last: bool,
               record_start_index: int = 0, record_length: int = 0, surface: str = "",
               stamp=None):
    """A filled ``nbvs_msgs/SignalBlock``."""
    from nbvs_msgs.msg import SignalBlock

    msg = SignalBlock()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.run_id = run_id
    msg.signal = signal
    msg.unit = unit
    msg.surface = surface
    msg.first_sample_index = int(first_sample_index)
    msg.record_start_index = int(record_start_index)
    msg.record_length = int(record_length)
    msg.sample_rate_hz = float(sample_rate_hz)
    msg.block_index = int(block_index)
    msg.last = bool(last)
    msg.data = to_float_array(data)
    return msg


def block_data(msg) -> NDArray[np.float64]:
    """The samples of a SignalBlock as a read-only float64 array (no copy)."""
    return np.frombuffer(msg.data, dtype=np.float64)


class StreamError(RuntimeError):
    """A run's blocks are inconsistent: a gap, an overlap, a change of rate or unit."""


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

    def add(self, msg) -> None:
        """Append a block; on inconsistency set ``error`` and raise StreamError."""
        try:
            self._add(msg)
        except StreamError as exc:
            self.error = str(exc)
            raise

    def _add(self, msg) -> None:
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

    def _lost(self, msg) -> str:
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
            raise StreamError(f"run {self.run_id}: incomplete, {self.next_index} samples "
                              f"in {self.next_block} blocks and no last block")
        x = self.samples
        stop = self.record_start_index + self.record_length
        if self.record_length == 0 or stop > x.size:
            raise StreamError(f"run {self.run_id}: record [{self.record_start_index}, {stop}) "
                              f"outside the {x.size} received samples")
        return x[self.record_start_index:stop]


def split_blocks(n_samples: int, block_samples: int) -> list[tuple[int, int]]:
    """[(start, stop), ...] covering ``n_samples`` in blocks of ``block_samples``."""
    if block_samples < 1:
        raise ValueError(f"block_samples = {block_samples} must be >= 1")
    return [(i, min(i + block_samples, n_samples)) for i in range(0, n_samples, block_samples)]


class RunCollector:
    """Assembles runs from a block topic; thread-safe waits for a run to complete.

    ``keep`` bounds the memory: the oldest completed runs are dropped beyond it.  With
    ``only_expected`` set, blocks of runs nobody ``expect``-ed are ignored.  The callback group
    must be mutually exclusive (the default): a reentrant group would hand consecutive blocks
    to different executor threads and reorder them.
    """

    def __init__(self, node, topic: str, keep: int = 16, only_expected: bool = False,
                 callback_group=None) -> None:
        import threading
        from collections import OrderedDict

        from nbvs_msgs.msg import SignalBlock

        self.keep = keep
        self.only_expected = only_expected
        self.runs: OrderedDict[str, RunAssembler] = OrderedDict()
        self.evicted: list[str] = []  # ids dropped to respect ``keep`` (for error messages)
        self.cond = threading.Condition()
        self.topic = topic
        self.sub = node.create_subscription(SignalBlock, topic, self._on_block, BLOCK_QOS,
                                            callback_group=callback_group)

    def expect(self, run_id: str) -> None:
        with self.cond:
            self.runs[run_id] = RunAssembler(run_id)
            self._trim()

    def _trim(self) -> None:
        while len(self.runs) > self.keep:
            old, _ = self.runs.popitem(last=False)
            self.evicted.append(old)
            del self.evicted[:-100]

    def _on_block(self, msg) -> None:
        with self.cond:
            asm = self.runs.get(msg.run_id)
            if asm is not None and asm.complete and msg.block_index == 0 and \
                    not self.only_expected:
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

    def wait(self, run_id: str, timeout_s: float, abort=None) -> RunAssembler:
        """Block until ``run_id`` is complete (or failed); StreamError on timeout or abort()."""
        import time

        deadline = time.monotonic() + timeout_s
        with self.cond:
            while True:
                if abort is not None and abort():
                    raise StreamError(f"run {run_id}: stopped waiting (shutting down)")
                asm = self.runs.get(run_id)
                if asm is not None and (asm.complete or asm.error):
                    if asm.error:
                        raise StreamError(asm.error)
                    return asm
                left = deadline - time.monotonic()
                if left <= 0:
                    got = asm.next_index if asm is not None else 0
                    raise StreamError(f"run {run_id}: {self.topic} incomplete after "
                                      f"{timeout_s:g} s ({got} samples received)")
                self.cond.wait(min(left, 0.1))
