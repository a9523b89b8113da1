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
the board's own clock).  Every ``nidaqmx`` error becomes a :class:`~.faults.DaqFault`: the
DAQmx code, the channel, NI's first message line and a one-line fix.  The block-streaming
protocol of a run is :class:`~.streamer.BlockStreamer`.
"""

from __future__ import annotations

import importlib.metadata
import itertools
import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...core.control.latency import Latency, estimate_latency, probe_signal
from ...core.model.waveform import ramp_down
from .faults import DaqFault, as_fault, fault

TERMINAL_CONFIGS = ("DEFAULT", "DIFF", "RSE", "NRSE", "PSEUDO_DIFF")

#: Samples per read of an acquire (8 bytes each: a gRPC message well below 4 MiB).
ACQUIRE_CHUNK_SAMPLES = 1 << 17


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
    try:
        return importlib.metadata.version("nidaqmx")
    except importlib.metadata.PackageNotFoundError:
        return ""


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
        import nidaqmx.errors  # noqa: PLC0415 - optional 'daq' extra

        try:
            yield
        except nidaqmx.errors.Error as exc:
            if isinstance(exc, nidaqmx.errors.RpcError):
                # The server died or is unreachable: the next task gets a new channel (tasks
                # still holding this one fail as before).  A kept channel sits in gRPC's
                # reconnect backoff (1 s, growing): a server back at once was refused again.
                self._channel = None
            raise as_fault(exc, channel, self.cfg.grpc_address, self.cfg.device) from None

    def fault(self, name: str, channel: str, message: str) -> DaqFault:
        """The :class:`DaqFault` of ``DAQmxErrors.<name>`` found before asking the board."""
        return fault(name, channel, message, self.cfg.grpc_address, self.cfg.device)

    def task(self, role: str) -> Any:
        """A new ``nidaqmx.Task`` (over gRPC when ``grpc_address`` is set)."""
        import nidaqmx  # noqa: PLC0415 - optional 'daq' extra

        name = _task_name(role)
        if not self.cfg.grpc_address:
            return nidaqmx.Task(name)
        import grpc  # noqa: PLC0415 - optional 'daq' extra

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
        from nidaqmx.constants import TerminalConfiguration  # noqa: PLC0415 - optional 'daq' extra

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
            raise self.fault(
                "INVALID_AO_DATA_WRITE",
                self.cfg.ao_channel,
                f"AO sample {bad:.6g} V outside the channel's range [{self.cfg.ao_min_V:g}, "
                f"{self.cfg.ao_max_V:g}] V (refused before writing anything)",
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
        # optional 'daq' extra
        from nidaqmx.constants import AcquisitionType  # noqa: PLC0415
        from nidaqmx.stream_readers import AnalogSingleChannelReader  # noqa: PLC0415
        from nidaqmx.stream_writers import AnalogSingleChannelWriter  # noqa: PLC0415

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
        # optional 'daq' extra
        from nidaqmx.constants import AcquisitionType  # noqa: PLC0415
        from nidaqmx.stream_readers import AnalogSingleChannelReader  # noqa: PLC0415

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
        # optional 'daq' extra
        from nidaqmx.constants import AcquisitionType, RegenerationMode  # noqa: PLC0415
        from nidaqmx.stream_readers import AnalogSingleChannelReader  # noqa: PLC0415
        from nidaqmx.stream_writers import AnalogSingleChannelWriter  # noqa: PLC0415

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
            raise self.t.fault(
                "SAMPLES_NOT_YET_AVAILABLE", self.cfg.ai_channel, f"read {got} of {n} samples"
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
