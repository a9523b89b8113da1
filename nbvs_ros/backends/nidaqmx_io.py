"""The NI-DAQmx transport: AO + AI on one hardware sample clock through the real ``nidaqmx``.

ROS-free.  ``nidaqmx`` is imported lazily (inside the functions that talk to the board), so
the core and the sim path never load it; install it with ``pip install nbvs_ros[daq]``.
``grpc_address`` empty = the local NI-DAQmx driver; ``host:port`` = the NI gRPC Device
Server (or ``nbvs sim-daq``) through ``nidaqmx.GrpcSessionOptions``.

One run (:class:`RunStream`): an AO task (continuous, regeneration off, output buffer
``output_buffer_samples``) and an AI task clocked by ``/<device>/ao/SampleClock``
(continuous, input buffer ``input_buffer_samples``), with distinct task names (over gRPC the
session name must equal the task name).  Samples are written before the start (prefill),
the AI task is started first (armed: it waits for the AO clock) and the AO start clocks
both, so AI sample ``k`` is acquired at the clock edge of AO sample ``k``.  Data moves through
``AnalogSingleChannelWriter`` / ``AnalogSingleChannelReader`` (one attribute RPC plus the
data RPC each, where ``task.write``/``task.read`` query channel names and types every time).
Between runs, :meth:`DaqTransport.acquire` records the photodiode alone (a finite AI task on
the board's own clock).  Every ``nidaqmx`` error becomes a :class:`DaqFault`: the DAQmx
code, the channel, NI's first message line and a one-line fix.
"""

from __future__ import annotations

import itertools
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..core.control.latency import Latency, estimate_latency, probe_signal
from ..core.model.waveform import ramp_down
from .base import BackendError

TERMINAL_CONFIGS = ("DEFAULT", "DIFF", "RSE", "NRSE", "PSEUDO_DIFF")

# DAQmx error codes (nidaqmx.error_codes.DAQmxErrors) the fixes below know.
INVALID_AO_DATA_WRITE = -200561  # AO samples outside the channel's range
INVALID_ATTRIBUTE_VALUE = -200077  # e.g. min/max or rate outside what the device supports
GEN_STOPPED_TO_PREVENT_REGEN = -200290  # AO underflow (no new samples in time)
DAC_UNDERFLOW = -200018
SAMPLES_NOT_YET_AVAILABLE = -200284  # read timeout
SAMPLES_NO_LONGER_AVAILABLE = -200279  # AI overflow
NO_MORE_SPACE = -200293  # AO buffer full
INVALID_DEVICE_ID = -200220
PHYSICAL_CHAN_DOES_NOT_EXIST = -200170
INVALID_TASK = -200088

#: Samples per read of an acquire (8 bytes each: a gRPC message well below 4 MiB).
ACQUIRE_CHUNK_SAMPLES = 1 << 17


class DaqFault(BackendError):
    """A DAQmx error: ``code`` (None for a transport error), ``channel``, one-line message."""

    def __init__(self, code: int | None, channel: str, message: str, fix: str) -> None:
        what = f"DAQmx error {code}" if code is not None else "NI-DAQmx transport error"
        super().__init__(f"{what} on {channel}: {message}; fix: {fix}")
        self.code, self.channel, self.reason, self.fix = code, channel, message, fix


@dataclass(frozen=True)
class DaqConfig:
    """Channels, ranges (V at the DAQ), clock and buffers of the rig's DAQ."""

    device: str = "Dev1"
    ao_channel: str = "Dev1/ao0"
    ai_channel: str = "Dev1/ai0"
    latency_ai_channel: str = "Dev1/ai1"
    ao_min_V: float = -10.0
    ao_max_V: float = 10.0
    ai_min_V: float = -10.0
    ai_max_V: float = 10.0
    ai_terminal_config: str = "DIFF"
    sample_rate_Hz: float = 50_000.0
    output_buffer_samples: int = 100_000
    input_buffer_samples: int = 100_000
    grpc_address: str = ""
    timeout_s: float = 2.0

    def __post_init__(self) -> None:
        for name in ("ao_channel", "ai_channel", "latency_ai_channel"):
            value = getattr(self, name)
            if not value.startswith(self.device + "/"):
                raise ValueError(
                    f"{name} {value!r} is not on device {self.device!r}; name it "
                    f"{self.device}/<channel> or change device"
                )
        if not self.ao_min_V <= 0.0 <= self.ao_max_V or self.ao_min_V >= self.ao_max_V:
            raise ValueError(
                f"AO range [{self.ao_min_V:g}, {self.ao_max_V:g}] V must contain 0 V (the idle "
                "output) with ao_min_v < ao_max_v"
            )
        if self.ai_min_V >= self.ai_max_V:
            raise ValueError(f"AI range [{self.ai_min_V:g}, {self.ai_max_V:g}] V is empty")
        if self.ai_terminal_config not in TERMINAL_CONFIGS:
            raise ValueError(f"ai_terminal_config must be one of {', '.join(TERMINAL_CONFIGS)}")

    @property
    def transport(self) -> str:
        return f"grpc {self.grpc_address}" if self.grpc_address else "local NI-DAQmx driver"


def nidaqmx_version() -> str:
    """The installed ``nidaqmx`` package version ('' when it is not installed)."""
    import importlib.metadata

    try:
        return importlib.metadata.version("nidaqmx")
    except importlib.metadata.PackageNotFoundError:
        return ""


def fix_for(code: int | None, cfg: DaqConfig, rpc_status: str = "") -> str:
    """The one-line fix for DAQmx error ``code`` (or gRPC status ``rpc_status``)."""
    where = "config/daq_rig.yaml"
    if code is None:
        if rpc_status == "UNIMPLEMENTED":
            return "the gRPC server lacks this call: upgrade the NI gRPC Device Server"
        return (
            f"start the NI gRPC Device Server (or `nbvs sim-daq`) at {cfg.grpc_address}, or "
            f"set grpc_address in {where} ('' = the local NI-DAQmx driver)"
            if cfg.grpc_address
            else "install and start the NI-DAQmx driver, or set grpc_address in " + where
        )
    if code in (INVALID_AO_DATA_WRITE, INVALID_ATTRIBUTE_VALUE):
        return (
            "lower the amplitude, or raise ao_max_v / lower ao_min_v (within the amplifier's "
            f"input range and the board's) in {where}"
        )
    if code in (GEN_STOPPED_TO_PREVENT_REGEN, DAC_UNDERFLOW):
        return (
            f"the commands came too late: raise prefill_blocks or output_buffer_samples in "
            f"{where}, or lower the sample rate"
        )
    if code == NO_MORE_SPACE:
        return f"raise output_buffer_samples or lower prefill_blocks in {where}"
    if code == SAMPLES_NOT_YET_AVAILABLE:
        return (
            f"AI samples did not arrive: check the AI clock (/{cfg.device}/ao/SampleClock) and "
            f"the wiring, or raise read_timeout_s in {where}"
        )
    if code == SAMPLES_NO_LONGER_AVAILABLE:
        return f"AI was read too late: raise input_buffer_samples in {where}"
    if code in (INVALID_DEVICE_ID, PHYSICAL_CHAN_DOES_NOT_EXIST):
        return (
            f"check device / ao_channel / ai_channel / latency_ai_channel in {where} against "
            "NI MAX (or the simulated device)"
        )
    return f"see NI-DAQmx error {code} in NI's error reference"


def _channel_in(message: str, default: str) -> str:
    """The channel a DAQmx message names ('Channel Name: x' / 'Physical Channel Name: x')."""
    m = re.search(r"(?:Physical )?Channel Name:\s*(\S+)", message)
    if not m:
        return default
    return m.group(1) if "/" in m.group(1) or not default.endswith(m.group(1)) else default


def as_fault(exc: BaseException, cfg: DaqConfig, channel: str) -> DaqFault:
    """The :class:`DaqFault` of a ``nidaqmx`` exception raised while working on ``channel``."""
    import nidaqmx.errors

    text = str(exc)
    first = next((ln.strip() for ln in text.splitlines() if ln.strip()), type(exc).__name__)
    if isinstance(exc, nidaqmx.errors.RpcError):
        status = getattr(getattr(exc, "rpc_code", None), "name", "")
        first = first.removeprefix(f"StatusCode.{status}: ") if status else first
        return DaqFault(
            None, channel, f"gRPC {status or 'error'}: {first}", fix_for(None, cfg, status)
        )
    code = getattr(exc, "error_code", None)
    code = int(code) if isinstance(code, int) else None
    return DaqFault(code, _channel_in(text, channel), first, fix_for(code, cfg))


_names = itertools.count()


def _task_name(role: str) -> str:
    """A task name unique on the server (the gRPC session name is the task name, and a
    reused name would attach to a stale task left by a crashed process)."""
    return f"nbvs_{role}_{os.getpid()}_{next(_names)}"


class DaqTransport:
    """Opens the tasks of the rig's DAQ; every call raises :class:`DaqFault` on error."""

    def __init__(self, cfg: DaqConfig) -> None:
        self.cfg = cfg
        self._channel: Any = None

    # -------------------------------------------------------------- plumbing
    @contextmanager
    def faults(self, channel: str) -> Iterator[None]:
        """Turn every nidaqmx error inside the block into a DaqFault about ``channel``."""
        import nidaqmx.errors

        try:
            yield
        except nidaqmx.errors.Error as exc:
            if isinstance(exc, nidaqmx.errors.RpcError):
                # The server died or is unreachable: the next task gets a new channel (tasks
                # still holding this one fail as before).  A kept channel sits in gRPC's
                # reconnect backoff (1 s, growing): a server back at once was refused again.
                self._channel = None
            raise as_fault(exc, self.cfg, channel) from None

    def task(self, role: str) -> Any:
        """A new ``nidaqmx.Task`` (over gRPC when ``grpc_address`` is set)."""
        import nidaqmx

        name = _task_name(role)
        if not self.cfg.grpc_address:
            return nidaqmx.Task(name)
        import grpc

        if self._channel is None:
            # its own subchannel: not one shared with (and backing off like) a dead channel's
            self._channel = grpc.insecure_channel(
                self.cfg.grpc_address, options=[("grpc.use_local_subchannel_pool", 1)]
            )
        return nidaqmx.Task(name, grpc_options=nidaqmx.GrpcSessionOptions(self._channel, name))

    def _ao(self, task: Any) -> None:
        task.ao_channels.add_ao_voltage_chan(
            self.cfg.ao_channel, min_val=self.cfg.ao_min_V, max_val=self.cfg.ao_max_V
        )

    def _ai(self, task: Any, channel: str) -> None:
        from nidaqmx.constants import TerminalConfiguration

        task.ai_channels.add_ai_voltage_chan(
            channel,
            terminal_config=TerminalConfiguration[self.cfg.ai_terminal_config],
            min_val=self.cfg.ai_min_V,
            max_val=self.cfg.ai_max_V,
        )

    def check_range(self, samples_V: NDArray[np.float64]) -> None:
        """DaqFault (code -200561, nothing written) when a sample lies outside the AO range."""
        if samples_V.size == 0:
            return
        lo, hi = float(samples_V.min()), float(samples_V.max())
        if lo < self.cfg.ao_min_V or hi > self.cfg.ao_max_V:
            bad = hi if hi > self.cfg.ao_max_V else lo
            raise DaqFault(
                INVALID_AO_DATA_WRITE,
                self.cfg.ao_channel,
                f"AO sample {bad:.6g} V outside the channel's range [{self.cfg.ao_min_V:g}, "
                f"{self.cfg.ao_max_V:g}] V (refused before writing anything)",
                fix_for(INVALID_AO_DATA_WRITE, self.cfg),
            )

    # -------------------------------------------------------------- operations
    def open_run(self) -> RunStream:
        """AO + AI tasks configured for one streamed run (not started)."""
        return RunStream(self)

    def play_finite(
        self, samples_V: NDArray[np.float64], ai_channel: str | None = None
    ) -> NDArray[np.float64] | None:
        """Play ``samples_V`` once on AO (finite, sample-clocked), reading ``ai_channel`` on
        the same clock if given; returns the AI samples (or None).  Tasks are cleared after."""
        from nidaqmx.constants import AcquisitionType
        from nidaqmx.stream_readers import AnalogSingleChannelReader
        from nidaqmx.stream_writers import AnalogSingleChannelWriter

        cfg, n = self.cfg, int(samples_V.size)
        self.check_range(samples_V)
        tasks: list[Any] = []
        try:
            with self.faults(cfg.ao_channel):
                ao = self.task("ao_finite")
                tasks.append(ao)
                self._ao(ao)
                ao.timing.cfg_samp_clk_timing(
                    cfg.sample_rate_Hz, sample_mode=AcquisitionType.FINITE, samps_per_chan=n
                )
            ai = None
            if ai_channel is not None:
                with self.faults(ai_channel):
                    ai = self.task("ai_finite")
                    tasks.append(ai)
                    self._ai(ai, ai_channel)
                    ai.timing.cfg_samp_clk_timing(
                        cfg.sample_rate_Hz,
                        source=f"/{cfg.device}/ao/SampleClock",
                        sample_mode=AcquisitionType.FINITE,
                        samps_per_chan=n,
                    )
            with self.faults(cfg.ao_channel):
                AnalogSingleChannelWriter(ao.out_stream).write_many_sample(
                    np.ascontiguousarray(samples_V, dtype=np.float64), timeout=cfg.timeout_s
                )
            out = None
            with self.faults(ai_channel or cfg.ao_channel):
                if ai is not None:
                    ai.start()
                ao.start()
                wait_s = n / cfg.sample_rate_Hz + cfg.timeout_s
                if ai is not None:
                    out = np.zeros(n)
                    AnalogSingleChannelReader(ai.in_stream).read_many_sample(out, n, timeout=wait_s)
                ao.wait_until_done(timeout=wait_s)
            return out
        finally:
            _close_all(tasks)

    def acquire(
        self, rate_Hz: float, n: int, chunk: int = ACQUIRE_CHUNK_SAMPLES
    ) -> NDArray[np.float64]:
        """``n`` samples of ``ai_channel`` at ``rate_Hz`` (V): a finite AI task on the board's
        own sample clock, nothing generated (AO holds its value); read in chunks of at most
        ``chunk`` samples (a gRPC message stays below the client's 4 MiB default).  The task
        is cleared after; every nidaqmx error is a :class:`DaqFault`."""
        from nidaqmx.constants import AcquisitionType
        from nidaqmx.stream_readers import AnalogSingleChannelReader

        cfg, n = self.cfg, int(n)
        tasks: list[Any] = []
        out = np.zeros(n)
        try:
            with self.faults(cfg.ai_channel):
                ai = self.task("ai_acquire")
                tasks.append(ai)
                self._ai(ai, cfg.ai_channel)
                ai.timing.cfg_samp_clk_timing(
                    float(rate_Hz), sample_mode=AcquisitionType.FINITE, samps_per_chan=n
                )
                reader = AnalogSingleChannelReader(ai.in_stream)
                ai.start()
                got = 0
                while got < n:
                    k = min(int(chunk), n - got)
                    part = np.zeros(k)
                    reader.read_many_sample(part, k, timeout=k / rate_Hz + cfg.timeout_s)
                    out[got : got + k] = part
                    got += k
                ai.stop()
            return out
        finally:
            _close_all(tasks)

    def ramp_to_zero(self, from_V: float, ramp_s: float) -> None:
        """Bring AO to 0 V: a raised-cosine from ``from_V`` (a few zeros when already there),
        played as a short finite generation; the channel then holds 0 V."""
        from_V = float(np.clip(from_V, self.cfg.ao_min_V, self.cfg.ao_max_V))
        ramp = ramp_down(from_V, self.cfg.sample_rate_Hz, ramp_s) if from_V else np.zeros(16)
        self.play_finite(np.concatenate((ramp, np.zeros(4))))

    def measure_latency(self, amplitude_V: float, n: int) -> Latency:
        """AO -> AI latency (samples) through ``latency_ai_channel``: a +-``amplitude_V``
        probe of ``n`` samples on the AO channel, cross-correlated with the loopback.
        Meaningful only when that AI channel is wired to the AO output (a loopback)."""
        tail = max(16, n // 8)
        x = probe_signal(n, amplitude_V, tail)
        y = self.play_finite(x, self.cfg.latency_ai_channel)
        assert y is not None
        return estimate_latency(x, y, max_lag=tail - 1)


class RunStream:
    """One streamed run: prefill, start, then write and read blocks; stop; close."""

    def __init__(self, transport: DaqTransport) -> None:
        from nidaqmx.constants import AcquisitionType, RegenerationMode
        from nidaqmx.stream_readers import AnalogSingleChannelReader
        from nidaqmx.stream_writers import AnalogSingleChannelWriter

        self.t = transport
        cfg = self.cfg = transport.cfg
        self.tasks: list[Any] = []
        self.started = False
        self.written = 0  # samples handed to AO (incl. the tail)
        self.read = 0  # samples read from AI
        try:
            with transport.faults(cfg.ao_channel):
                self.ao = transport.task("ao")
                self.tasks.append(self.ao)
                transport._ao(self.ao)
                self.ao.timing.cfg_samp_clk_timing(
                    cfg.sample_rate_Hz,
                    sample_mode=AcquisitionType.CONTINUOUS,
                    samps_per_chan=cfg.output_buffer_samples,
                )
                self.ao.out_stream.regen_mode = RegenerationMode.DONT_ALLOW_REGENERATION
                self.ao.out_stream.output_buf_size = cfg.output_buffer_samples
                self.writer = AnalogSingleChannelWriter(self.ao.out_stream)
            with transport.faults(cfg.ai_channel):
                self.ai = transport.task("ai")
                self.tasks.append(self.ai)
                transport._ai(self.ai, cfg.ai_channel)
                self.ai.timing.cfg_samp_clk_timing(
                    cfg.sample_rate_Hz,
                    source=f"/{cfg.device}/ao/SampleClock",
                    sample_mode=AcquisitionType.CONTINUOUS,
                    samps_per_chan=cfg.input_buffer_samples,
                )
                self.ai.in_stream.input_buf_size = cfg.input_buffer_samples
                self.reader = AnalogSingleChannelReader(self.ai.in_stream)
        except BaseException:
            self.close()
            raise

    def write(self, samples_V: NDArray[np.float64]) -> None:
        """Queue AO samples (range-checked first: nothing is written on a bad sample)."""
        self.t.check_range(samples_V)
        with self.t.faults(self.cfg.ao_channel):
            self.writer.write_many_sample(
                np.ascontiguousarray(samples_V, dtype=np.float64), timeout=self.cfg.timeout_s
            )
        self.written += int(samples_V.size)

    def start(self) -> None:
        """AI first (armed on the AO clock), then AO: both start on the same clock edge."""
        with self.t.faults(self.cfg.ai_channel):
            self.ai.start()
        with self.t.faults(self.cfg.ao_channel):
            self.ao.start()
        self.started = True

    def read_block(self, n: int) -> NDArray[np.float64]:
        """The next ``n`` AI samples (V); waits up to ``timeout_s`` beyond their due time."""
        out = np.zeros(int(n))
        timeout = n / self.cfg.sample_rate_Hz + self.cfg.timeout_s
        with self.t.faults(self.cfg.ai_channel):
            got = self.reader.read_many_sample(out, int(n), timeout=timeout)
        if got != n:
            raise DaqFault(
                SAMPLES_NOT_YET_AVAILABLE,
                self.cfg.ai_channel,
                f"read {got} of {n} samples",
                fix_for(SAMPLES_NOT_YET_AVAILABLE, self.cfg),
            )
        self.read += int(n)
        return out

    def generated(self) -> int:
        """AO samples generated so far (DAQmx's TotalSampPerChanGenerated)."""
        with self.t.faults(self.cfg.ao_channel):
            return int(self.ao.out_stream.total_samp_per_chan_generated)

    def stop(self) -> None:
        """Stop AO then AI (DAQmx reports a pending generation error, e.g. an underflow)."""
        try:
            with self.t.faults(self.cfg.ao_channel):
                self.ao.stop()
        finally:
            with self.t.faults(self.cfg.ai_channel):
                self.ai.stop()

    def close(self) -> None:
        """Clear both tasks; errors are dropped (the server may be gone)."""
        _close_all(self.tasks)
        self.tasks = []


def _close_all(tasks: list[Any]) -> None:
    for task in tasks:
        try:
            task.close()
        except Exception:  # noqa: BLE001 - best effort: the board or server may be gone
            pass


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
            raise DaqFault(
                NO_MORE_SPACE,
                self.cfg.ao_channel,
                f"{self.prefill} prefill blocks of {n} samples plus the stop tail need "
                f"{need} samples of AO buffer, output_buffer_samples is "
                f"{self.cfg.output_buffer_samples}",
                fix_for(NO_MORE_SPACE, self.cfg),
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
