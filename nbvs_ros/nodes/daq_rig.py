"""daq_rig: the real rig through NI-DAQmx, in sim_plant's place (same topics, same contract).

The rig side of the command stream (:mod:`nbvs_ros.nodes.rig_side`: stream checks, faults on
``/nbvs/rig/fault``, the watchdog, ``/nbvs/rig/acquire``, ``/nbvs/rig/info``) with a DAQ
behind it.

Subscribes command blocks on ``/nbvs/piezo/command`` (V at the piezo), divides them by
``amplifier_gain_v_per_v`` (V at the piezo per V at AO) and streams them to ``ao_channel``;
reads ``ai_channel`` (the photodiode deflection signal) on the AO sample clock in the same
block sizes and publishes ``/nbvs/raw/photodiode`` with the same run id, block and sample
indices, window and last flag, so the driver's acknowledgements, the sensor and the recorder
are unchanged.  Protocol (:class:`~nbvs_ros.backends.hardware.streamer.BlockStreamer`): the first
``prefill_blocks`` blocks (or the whole run if shorter) are written before the tasks start,
then one AI block is read per command block; keep ``prefill_blocks`` below the driver's
``window_blocks``.  AO holds 0 V between runs (the driver's ramp ends every run there).

Refused besides what every rig node refuses, with the DAQmx code and channel in the fault:
a block with samples outside [ao_min_v, ao_max_v] at AO (refused before it is written: code
-200561) and any DAQmx error mid-run (tasks stopped, AO ramped to 0 V when the board still
answers).  The node stays up for the next run.

At start-up the AO -> AI latency is measured with a +-``latency_probe_amplitude_v`` probe of
``latency_probe_samples`` on ``ao_channel`` read back on ``latency_ai_channel`` (meaningful
only when that AI is wired to the AO output: a loopback; amplitude 0 = skip), and the rig
description is latched on ``/nbvs/rig/info`` (JSON).  Bad parameters, or a DAQ
that cannot be reached at start-up, end the node with one line (exit status 2).

``/nbvs/rig/acquire`` records ``ai_channel`` alone between runs: a finite AI task on the
board's own sample clock at the asked rate, AO holding its value (0 V after a run); a DAQmx
error is answered with its code in one line.  ``in_contact`` is always false (the DAQ cannot
tell contact from a deflection: the probe controller judges by the force).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from nbvs_msgs.msg import SignalBlock
from numpy.typing import NDArray

from ..backends.hardware.faults import DaqFault
from ..backends.hardware.nidaqmx_io import (
    TERMINAL_CONFIGS,
    DaqConfig,
    DaqTransport,
    nidaqmx_version,
)
from ..backends.hardware.streamer import BlockStreamer
from ..core.model.rig import Sampling
from ..stream import block_data
from .defaults import DaqRigDefaults
from .params import Param, ParameterError, core_kwargs, field_param
from .rig_side import RIG_PARAMS, Recorded, RigNode
from .runner import run_node

_NODE = DaqRigDefaults()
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
        _NODE.amplifier_gain_v_per_v,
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
        _NODE.prefill_blocks,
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
    Param(
        "ramp_down_s",
        _NODE.ramp_down_s,
        "ramp to 0 V after a fault or the watchdog",
        "s",
        0.0,
        10.0,
    ),
    Param(
        "latency_probe_amplitude_v",
        _NODE.latency_probe_amplitude_v,
        "AO amplitude of the start-up latency probe; 0 = skip",
        "V",
        0.0,
        1.0,
    ),
    Param(
        "latency_probe_samples",
        _NODE.latency_probe_samples,
        "length of the latency probe",
        "samples",
        256,
        1_000_000,
    ),
    *RIG_PARAMS,
)
#: Read when used; every other parameter configures the DAQ once at start-up.
LIVE_PARAMS = ("watchdog_s",)
PARAMS = tuple(p if p.name in LIVE_PARAMS else replace(p, read_only=True) for p in _PARAMS)


def daq_config(p: dict) -> DaqConfig:
    return DaqConfig(**core_kwargs(DaqConfig, PARAMS, p))


class DaqRig(RigNode):
    FAULTS = (DaqFault,)
    RUN_VERB = "streaming"

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("daq_rig", PARAMS, **node_kwargs)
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
        self.serve(info)
        self.get_logger().info(
            f"ready: {self.cfg.ao_channel} -> amplifier x{self.gain:g}, {self.cfg.ai_channel} "
            f"at {self.cfg.sample_rate_Hz:g} Hz via {self.cfg.transport}; latency "
            f"{info['latency_samples']} samples (correlation {info['latency_correlation']:.3f})"
        )

    def start_up(self) -> dict[str, Any]:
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
        }

    # -- the rig side's hooks ---------------------------------------------------------------
    @property
    def sample_rate_Hz(self) -> float:
        return self.cfg.sample_rate_Hz

    @property
    def playing(self) -> bool:
        return self.streamer.active

    def play(self, msg: SignalBlock) -> list[tuple[SignalBlock, NDArray[np.float64]]]:
        """Piezo volts / gain to AO (range-checked before anything of the block is
        written); the AI blocks read so far."""
        ao_V = block_data(msg) / self.gain
        self.check_range(ao_V, msg)
        if msg.block_index == 0:
            self.streamer.begin()
        done = self.streamer.feed(ao_V, msg, bool(msg.last))
        for warning in self.streamer.warnings:
            self.get_logger().warning(f"run {msg.run_id}: {warning}")
        self.streamer.warnings.clear()
        return done

    def stop_run(self) -> str:
        """Stop the tasks and ramp AO to 0 V from the value it holds."""
        return self.streamer.abort() or "AO ramped to 0 V"

    def record(self, req: Any) -> Recorded:
        """The photodiode alone, recorded by the DAQ on its own clock (AO holds its value)."""
        volts = self.daq.acquire(float(req.sample_rate_hz), int(req.n_samples))
        # the DAQ cannot know contact: the probe controller judges by the force
        return Recorded(volts, False, f"{self.cfg.ai_channel} alone, AO holding its value")

    def check_range(self, ao_V: NDArray[np.float64], msg: SignalBlock) -> None:
        """Piezo volts whose AO value lies outside the AO range: refused, nothing written."""
        try:
            self.daq.check_range(ao_V)
        except DaqFault as fault:
            bad = float(ao_V.max() if ao_V.max() > self.cfg.ao_max_V else ao_V.min())
            raise DaqFault(
                fault.code,
                self.cfg.ao_channel,
                f"block {msg.block_index} asks {bad * self.gain:.6g} V at the piezo = "
                f"{bad:.6g} V at AO, outside [{self.cfg.ao_min_V:g}, {self.cfg.ao_max_V:g}] V "
                f"(amplifier gain {self.gain:g}); not written",
                "lower the amplitude or the driver's v_min/v_max, or raise ao_max_v / lower "
                "ao_min_v within the amplifier's input range (config/daq_rig.yaml)",
            ) from fault


def main() -> int:
    return run_node(DaqRig, num_threads=1)


if __name__ == "__main__":
    raise SystemExit(main())
