"""daq_rig: the real rig through NI-DAQmx, in sim_plant's place (same topics, same contract).

Subscribes command blocks on ``/nbvs/piezo/command`` (V at the piezo), divides them by
``amplifier_gain_v_per_v`` (V at the piezo per V at AO) and streams them to ``ao_channel``;
reads ``ai_channel`` (the photodiode deflection signal) on the AO sample clock in the same
block sizes and publishes ``/nbvs/raw/photodiode`` with the same run id, block and sample
indices, window and last flag, so the driver's acknowledgements, the sensor and the recorder
are unchanged.  Protocol (:class:`~nbvs_ros.backends.nidaqmx_io.BlockStreamer`): the first
``prefill_blocks`` blocks (or the whole run if shorter) are written before the tasks start,
then one AI block is read per command block; keep ``prefill_blocks`` below the driver's
``window_blocks``.  AO holds 0 V between runs (the driver's ramp ends every run there).

Refused, with a fault on ``/nbvs/rig/fault`` (JSON run_id, node, message, daqmx_error_code,
channel) so the driver fails the run at once: another sample rate, a sample gap, a block with
samples outside [ao_min_v, ao_max_v] at AO (refused before it is written: code -200561), any
DAQmx error mid-run (tasks stopped, AO ramped to 0 V when the board still answers), and a
command stream that stops for ``watchdog_s`` (AO ramped to 0 V).  The node stays up for the
next run.  At start-up the AO -> AI latency is measured with a +-``latency_probe_amplitude_v``
probe of ``latency_probe_samples`` on ``ao_channel`` read back on ``latency_ai_channel``
(meaningful only when that AI is wired to the AO output: a loopback; amplitude 0 = skip),
and the rig description is latched on ``/nbvs/rig/info`` (JSON).  Bad parameters, or a DAQ
that cannot be reached at start-up, end the node with one line (exit status 2).

``/nbvs/rig/acquire`` (nbvs_msgs/AcquireSignal, as sim_plant serves it) records
``ai_channel`` alone between runs: a finite AI task on the board's own sample clock at the
asked rate, AO holding its value (0 V after a run).  Refused in one line while a run
streams, for a non-finite or too high rate (``max_acquire_rate_hz``) or too many samples
(``max_acquire_samples``); a DAQmx error is answered with its code in one line and the node
stays up.  The record is a SignalBlock in V; ``in_contact`` is always false (the DAQ cannot
tell contact from a deflection: the probe controller judges by the force).
"""

from __future__ import annotations

import json
import time
from dataclasses import replace
from typing import Any

from nbvs_msgs.msg import SignalBlock
from nbvs_msgs.srv import AcquireSignal
from rclpy.node import Node
from std_msgs.msg import String

from ..backends.nidaqmx_io import (
    INVALID_AO_DATA_WRITE,
    TERMINAL_CONFIGS,
    BlockStreamer,
    DaqConfig,
    DaqFault,
    DaqTransport,
    nidaqmx_version,
)
from ..core.model.rig import Sampling
from ..graph import BLOCK_QOS, COMMAND_QOS, EVENT_QOS, LATCHED_QOS, Topics
from ..msgconv import derived_block, make_block
from ..stream import block_data
from .acquire import acquire_request_problem
from .guard import guarded_service
from .params import Param, ParameterError, core_kwargs, declare, field_param
from .runner import run_node

_D = DaqConfig()
_PARAMS = (
    Param("device", _D.device, "NI-DAQmx device name (NI MAX)", field="device"),
    Param(
        "ao_channel", _D.ao_channel, "AO channel to the piezo amplifier input", field="ao_channel"
    ),
    Param(
        "ai_channel",
        _D.ai_channel,
        "AI channel of the photodiode deflection signal",
        field="ai_channel",
    ),
    Param(
        "latency_ai_channel",
        _D.latency_ai_channel,
        "AI channel wired to the AO output (loopback) for the latency probe",
        field="latency_ai_channel",
    ),
    Param(
        "ao_min_v", _D.ao_min_V, "lowest AO voltage (at the DAQ)", "V", -10.5, 0.0, field="ao_min_V"
    ),
    Param(
        "ao_max_v", _D.ao_max_V, "highest AO voltage (at the DAQ)", "V", 0.0, 10.5, field="ao_max_V"
    ),
    Param("ai_min_v", _D.ai_min_V, "AI range minimum", "V", -10.5, 10.5, field="ai_min_V"),
    Param("ai_max_v", _D.ai_max_V, "AI range maximum", "V", -10.5, 10.5, field="ai_max_V"),
    Param(
        "ai_terminal_config",
        _D.ai_terminal_config,
        "AI terminal configuration",
        choices=TERMINAL_CONFIGS,
        field="ai_terminal_config",
    ),
    Param(
        "amplifier_gain_v_per_v",
        15.0,
        "piezo amplifier gain (V at the piezo per V at AO)",
        "V/V",
        1e-3,
        1e4,
    ),
    field_param(
        Sampling(), "sample_rate_Hz", "AO/AI sample rate (one hardware clock)", "Hz", 1.0, 1e7
    ),
    Param(
        "output_buffer_samples",
        _D.output_buffer_samples,
        "AO buffer",
        "samples",
        16,
        100_000_000,
        field="output_buffer_samples",
    ),
    Param(
        "input_buffer_samples",
        _D.input_buffer_samples,
        "AI buffer",
        "samples",
        16,
        100_000_000,
        field="input_buffer_samples",
    ),
    Param(
        "prefill_blocks",
        4,
        "command blocks written before the tasks start (below the driver's window_blocks)",
        "blocks",
        1,
        999,
    ),
    Param(
        "grpc_address",
        _D.grpc_address,
        "host:port of the NI gRPC Device Server (or nbvs "
        "sim-daq); empty = the local NI-DAQmx driver",
        field="grpc_address",
    ),
    Param(
        "read_timeout_s",
        _D.timeout_s,
        "wait for AI samples (and AO space) beyond their due time",
        "s",
        0.01,
        600.0,
        field="timeout_s",
    ),
    Param("ramp_down_s", 0.05, "ramp to 0 V after a fault or the watchdog", "s", 0.0, 10.0),
    Param("watchdog_s", 3.0, "ramp to 0 V when a run's commands stop this long", "s", 0.05, 600.0),
    Param(
        "latency_probe_amplitude_v",
        0.05,
        "AO amplitude of the start-up latency probe; 0 = skip",
        "V",
        0.0,
        1.0,
    ),
    Param("latency_probe_samples", 2000, "length of the latency probe", "samples", 256, 1_000_000),
    Param(
        "max_acquire_rate_hz",
        2e6,
        "highest sample rate of /nbvs/rig/acquire (the AI's single-channel rate)",
        "Hz",
        1.0,
        1e8,
    ),
    Param(
        "max_acquire_samples",
        2_000_000,
        "largest n_samples of /nbvs/rig/acquire",
        min=1,
        max=100_000_000,
    ),
)
#: Acquires of at least this many samples are logged at info level (others at debug).
LOGGED_ACQUIRE_SAMPLES = 10_000
#: Read when used; every other parameter configures the DAQ once at start-up.
LIVE_PARAMS = ("watchdog_s",)
PARAMS = tuple(p if p.name in LIVE_PARAMS else replace(p, read_only=True) for p in _PARAMS)


def daq_config(p: dict) -> DaqConfig:
    return DaqConfig(**core_kwargs(DaqConfig, PARAMS, p))


class DaqRig(Node):
    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("daq_rig", **node_kwargs)
        self.p = declare(self, PARAMS)
        try:
            self.cfg = daq_config(self.p)
        except ValueError as exc:
            raise ParameterError(f"daq_rig parameters are inconsistent: {exc}") from None
        self.gain = float(self.p["amplifier_gain_v_per_v"])
        self.daq = DaqTransport(self.cfg)
        self.streamer = BlockStreamer(self.daq, self.p["prefill_blocks"], self.p["ramp_down_s"])
        try:
            info = self.start_up()
        except DaqFault as fault:
            raise ParameterError(f"daq_rig cannot use the DAQ at start-up: {fault}") from None
        self.run_id = ""
        self.broken_run = ""
        self.stale_run = ""
        self.started_ns = self.get_clock().now().nanoseconds
        self.next_index = 0
        self.last_command_t = 0.0
        self.pub = self.create_publisher(SignalBlock, Topics.PHOTODIODE, BLOCK_QOS.profile())
        self.pub_fault = self.create_publisher(String, Topics.RIG_FAULT, EVENT_QOS.profile())
        self.pub_info = self.create_publisher(String, Topics.RIG_INFO, LATCHED_QOS.profile())
        self.pub_info.publish(String(data=json.dumps(info)))
        self.create_subscription(
            SignalBlock, Topics.COMMAND, self.on_command, COMMAND_QOS.profile()
        )
        self.create_timer(0.1, self.watchdog)
        self.create_service(AcquireSignal, Topics.RIG_ACQUIRE, self.on_acquire)
        self.get_logger().info(
            f"ready: {self.cfg.ao_channel} -> amplifier x{self.gain:g}, {self.cfg.ai_channel} "
            f"at {self.cfg.sample_rate_Hz:g} Hz via {self.cfg.transport}; latency "
            f"{info['latency_samples']} samples (correlation {info['latency_correlation']:.3f})"
        )

    def start_up(self) -> dict:
        """AO to 0 V, the latency probe, and the rig info to latch."""
        amp, n = self.p["latency_probe_amplitude_v"], self.p["latency_probe_samples"]
        if amp > 0:
            lat = self.daq.measure_latency(amp, n)
            samples, rho = lat.samples, lat.correlation
            if not lat.measured:
                self.get_logger().warning(
                    f"latency probe: no loopback seen on {self.cfg.latency_ai_channel} (peak "
                    f"correlation {rho:.3f}); wire it to {self.cfg.ao_channel} to measure it"
                )
        else:
            self.daq.ramp_to_zero(0.0, 0.0)  # start at 0 V
            samples, rho = -1, 0.0
        return {
            "backend": "nidaqmx",
            "transport": "grpc" if self.cfg.grpc_address else "local",
            "grpc_address": self.cfg.grpc_address,
            "nidaqmx_version": nidaqmx_version(),
            "device": self.cfg.device,
            "ao_channel": self.cfg.ao_channel,
            "ai_channel": self.cfg.ai_channel,
            "latency_ai_channel": self.cfg.latency_ai_channel,
            "latency_samples": samples,
            "latency_correlation": rho,
            "sample_rate_hz": self.cfg.sample_rate_Hz,
            "amplifier_gain_v_per_v": self.gain,
            "ao_range_v": [self.cfg.ao_min_V, self.cfg.ao_max_V],
            "ai_range_v": [self.cfg.ai_min_V, self.cfg.ai_max_V],
            "ai_terminal_config": self.cfg.ai_terminal_config,
            "acquire": True,
            "max_acquire_rate_hz": self.p["max_acquire_rate_hz"],
            "max_acquire_samples": self.p["max_acquire_samples"],
        }

    def on_command(self, msg: SignalBlock) -> None:
        if msg.run_id == self.broken_run:
            return
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if stamp_ns < self.started_ns:
            if msg.run_id != self.stale_run:  # history replayed to a late node: never play it
                self.stale_run = msg.run_id
                self.get_logger().warning(f"ignoring run {msg.run_id}: commanded before start")
            return
        rate = self.cfg.sample_rate_Hz
        if abs(msg.sample_rate_hz - rate) > 1e-9 * rate:
            self.fail(
                msg.run_id,
                f"run {msg.run_id} is commanded at {msg.sample_rate_hz:g} Hz but daq_rig clocks "
                f"the DAQ at {rate:g} Hz; set the same sample_rate_hz for z_piezo_driver and "
                "daq_rig",
            )
            return
        try:
            ao_V = block_data(msg) / self.gain
            self.check_range(ao_V, msg)  # before anything of the block is written
            if msg.block_index == 0:
                self.run_id, self.next_index = msg.run_id, 0
                self.streamer.begin()
            elif (
                not self.streamer.active
                or msg.run_id != self.run_id
                or msg.first_sample_index != self.next_index
            ):
                self.fail(
                    msg.run_id,
                    f"command gap: expected {self.run_id} sample {self.next_index}, got "
                    f"{msg.run_id} sample {msg.first_sample_index}",
                )
                return
            done = self.streamer.feed(ao_V, msg, bool(msg.last))
        except DaqFault as fault:
            self.fail(msg.run_id, str(fault), fault)
            return
        except Exception as exc:  # noqa: BLE001 - any other failure must still ramp AO to 0 V
            self.fail(msg.run_id, f"internal error in daq_rig: {type(exc).__name__}: {exc}")
            return
        self.next_index += int(ao_V.size)
        self.last_command_t = time.monotonic()
        for cmd, ai_V in done:
            self.pub.publish(
                derived_block(cmd, "photodiode", "V", ai_V, stamp=self.get_clock().now().to_msg())
            )
        for warning in self.streamer.warnings:
            self.get_logger().warning(f"run {msg.run_id}: {warning}")
        self.streamer.warnings.clear()

    def check_range(self, ao_V, msg: SignalBlock) -> None:
        """Piezo volts whose AO value lies outside the AO range: refused, nothing written."""
        try:
            self.daq.check_range(ao_V)
        except DaqFault as fault:
            bad = float(ao_V.max() if ao_V.max() > self.cfg.ao_max_V else ao_V.min())
            raise DaqFault(
                INVALID_AO_DATA_WRITE,
                self.cfg.ao_channel,
                f"block {msg.block_index} asks {bad * self.gain:.6g} V at the piezo = "
                f"{bad:.6g} V at AO, outside [{self.cfg.ao_min_V:g}, {self.cfg.ao_max_V:g}] V "
                f"(amplifier gain {self.gain:g}); not written",
                "lower the amplitude or the driver's v_min/v_max, or raise ao_max_v / lower "
                "ao_min_v within the amplifier's input range (config/daq_rig.yaml)",
            ) from fault

    # -- /nbvs/rig/acquire ------------------------------------------------------------------
    def acquire_problem(self, req) -> str | None:
        """Why ``req`` is refused (one line), or None."""
        if self.streamer.active:
            return f"run {self.run_id} is streaming; acquire the photodiode between runs"
        return acquire_request_problem(
            req, self.p["max_acquire_rate_hz"], self.p["max_acquire_samples"]
        )

    @guarded_service("acquire")
    def on_acquire(self, req, resp):
        """The photodiode alone, recorded by the DAQ on its own clock (AO holds its value)."""
        try:
            why = self.acquire_problem(req)
            if why is not None:
                resp.success, resp.message = False, why
                self.get_logger().warning(f"acquire refused: {why}")
                return resp
            rate, n = float(req.sample_rate_hz), int(req.n_samples)
            volts = self.daq.acquire(rate, n)
        except DaqFault as fault:
            resp.success, resp.message = False, f"acquire failed: {fault}"
            self.get_logger().error(resp.message)
            return resp
        except Exception as exc:  # noqa: BLE001 - answer, never die
            resp.success = False
            resp.message = f"acquire failed: internal error in daq_rig: {type(exc).__name__}: {exc}"
            self.get_logger().error(resp.message)
            return resp
        resp.record = make_block(
            req.run_id, "photodiode", "V", volts, first_sample_index=0, sample_rate_hz=rate,
            block_index=0, last=True, record_start_index=0, record_length=n,
            stamp=self.get_clock().now().to_msg(),
        )  # fmt: skip
        resp.in_contact = False  # the DAQ cannot know: the probe controller judges by force
        resp.success = True
        resp.message = (
            f"acquired {n} samples of {self.cfg.ai_channel} at {rate:g} Hz ({n / rate:g} s)"
        )
        log = self.get_logger()
        (log.info if n >= LOGGED_ACQUIRE_SAMPLES else log.debug)(f"{req.run_id}: {resp.message}")
        return resp

    def watchdog(self) -> None:
        if not self.streamer.active:
            return
        if time.monotonic() - self.last_command_t < self.p["watchdog_s"]:
            return
        self.fail(
            self.run_id,
            f"command stream of run {self.run_id} stopped for > {self.p['watchdog_s']:g} s at "
            f"sample {self.next_index} (driver gone?)",
        )

    def before_shutdown(self) -> None:
        if self.streamer.active:
            self.fail(self.run_id, f"shutting down during run {self.run_id}")

    def fail(self, run_id: str, why: str, fault: DaqFault | None = None) -> None:
        """End ``run_id`` (stop, ramp AO to 0 V if it was playing), log one line, tell the
        driver on /nbvs/rig/fault; the rest of the run is refused."""
        ramp = ""
        if self.streamer.active and run_id == self.run_id:
            ramp = self.streamer.abort() or "AO ramped to 0 V"
        self.broken_run = run_id
        self.get_logger().error(f"run {run_id} refused: {why}" + (f" ({ramp})" if ramp else ""))
        fault_json = {
            "run_id": run_id,
            "node": self.get_name(),
            "message": why,
            "daqmx_error_code": fault.code if fault is not None else None,
            "channel": fault.channel if fault is not None else "",
        }
        self.pub_fault.publish(String(data=json.dumps(fault_json)))


def main() -> int:
    return run_node(DaqRig, num_threads=1)


if __name__ == "__main__":
    raise SystemExit(main())
