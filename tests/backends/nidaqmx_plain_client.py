"""A plain nidaqmx program (no nbvs_ros imports): drives an NI-DAQmx device over gRPC.

Usage: ``python nidaqmx_plain_client.py ADDRESS SCENARIO [OUT.npz]``; prints one JSON object.
Scenarios:

* ``finite``: AO ao0 1000 samples + AI ai0:1 1000 samples at 50 kHz, AI clocked by
  /Dev1/ao/SampleClock and started by /Dev1/ao/StartTrigger; saves ao, ai to OUT.npz.
* ``stream``: continuous 50 kHz AO (regeneration off) + AI on the AO clock, stream writer and
  reader, blocks of 5000 for 2 s; then stops writing and reports the error that follows.
* ``errors``: over-range write, read timeout, unknown channel, unknown device.
* ``unimplemented``: a call whose RPC the device does not implement.
"""

from __future__ import annotations

import json
import sys
import time

import grpc
import nidaqmx
import numpy as np
from nidaqmx.constants import AcquisitionType, RegenerationMode, TerminalConfiguration
from nidaqmx.errors import DaqError, RpcError
from nidaqmx.stream_readers import AnalogMultiChannelReader
from nidaqmx.stream_writers import AnalogSingleChannelWriter

RATE = 50_000.0


def task(channel, name):
    return nidaqmx.Task(name, grpc_options=nidaqmx.GrpcSessionOptions(channel, name))


def daq_error(e: Exception) -> dict:
    return {
        "type": type(e).__name__,
        "code": getattr(e, "error_code", None),
        "message": str(e),
        "samps_read": getattr(e, "samps_per_chan_read", None),
    }


def finite(channel, out: str) -> dict:
    n = 1000
    t = np.arange(n) / RATE
    ao = 1.0 + 0.5 * np.sin(2 * np.pi * 1000.0 * t) + 0.2 * np.sin(2 * np.pi * 3700.0 * t)
    with task(channel, "ao") as ao_task, task(channel, "ai") as ai_task:
        ao_task.ao_channels.add_ao_voltage_chan("Dev1/ao0", min_val=-10.0, max_val=10.0)
        ai_task.ai_channels.add_ai_voltage_chan(
            "Dev1/ai0:1", terminal_config=TerminalConfiguration.DIFF, min_val=-10, max_val=10
        )
        ao_task.timing.cfg_samp_clk_timing(
            RATE, sample_mode=AcquisitionType.FINITE, samps_per_chan=n
        )
        ai_task.timing.cfg_samp_clk_timing(
            RATE,
            source="/Dev1/ao/SampleClock",
            sample_mode=AcquisitionType.FINITE,
            samps_per_chan=n,
        )
        ai_task.triggers.start_trigger.cfg_dig_edge_start_trig("/Dev1/ao/StartTrigger")
        written = ao_task.write(ao, auto_start=False)
        ai_task.start()
        ao_task.start()
        ao_task.wait_until_done(timeout=10.0)
        data = np.asarray(ai_task.read(number_of_samples_per_channel=n, timeout=10.0))
        generated = ao_task.out_stream.total_samp_per_chan_generated
        info = {
            "written": written,
            "generated": generated,
            "ai_channels": ai_task.channel_names,
            "ai_shape": list(data.shape),
            "samp_clk_src": ai_task.timing.samp_clk_src,
        }
        ao_task.stop()
        ai_task.stop()
    np.savez(out, ao=ao, ai=data)
    return info


def stream(channel) -> dict:
    block = 5000
    with task(channel, "ao") as ao_task, task(channel, "ai") as ai_task:
        ao_task.ao_channels.add_ao_voltage_chan("Dev1/ao0", min_val=-10.0, max_val=10.0)
        ai_task.ai_channels.add_ai_voltage_chan("Dev1/ai0:1", min_val=-10.0, max_val=10.0)
        ao_task.timing.cfg_samp_clk_timing(RATE, sample_mode=AcquisitionType.CONTINUOUS)
        ai_task.timing.cfg_samp_clk_timing(
            RATE, source="/Dev1/ao/SampleClock", sample_mode=AcquisitionType.CONTINUOUS
        )
        ao_task.out_stream.regen_mode = RegenerationMode.DONT_ALLOW_REGENERATION
        ao_task.out_stream.output_buf_size = 4 * block
        writer = AnalogSingleChannelWriter(ao_task.out_stream)
        reader = AnalogMultiChannelReader(ai_task.in_stream)
        k = np.arange(block)
        chunk = lambda i: 0.5 * np.sin(2 * np.pi * (i * block + k) / 500.0)  # noqa: E731
        for i in range(2):
            writer.write_many_sample(chunk(i))
        ai_task.start()
        ao_task.start()
        buf = np.zeros((2, block))
        n_blocks = int(2.0 * RATE / block)
        worst = 0.0
        t0 = time.monotonic()
        for i in range(n_blocks):
            writer.write_many_sample(chunk(i + 2), timeout=5.0)
            reader.read_many_sample(buf, block, timeout=5.0)
            expect = chunk(i)
            worst = max(worst, float(np.max(np.abs(buf[1, 3:] - expect[:-3]))))
        elapsed = time.monotonic() - t0
        result = {"blocks": n_blocks, "elapsed_s": elapsed, "loopback_err": worst}
        time.sleep(0.5)  # stop writing: the 2 blocks still buffered run out after 0.2 s
        try:
            writer.write_many_sample(chunk(0), timeout=1.0)
            result["after_stop"] = None
        except DaqError as e:
            result["after_stop"] = daq_error(e)
        try:
            ao_task.stop()
            result["stop"] = None
        except DaqError as e:
            result["stop"] = daq_error(e)
        generated = ao_task.out_stream.total_samp_per_chan_generated
        result["generated"] = generated
    return result


def errors(channel) -> dict:
    out = {}
    with task(channel, "ao") as ao_task:
        ao_task.ao_channels.add_ao_voltage_chan("Dev1/ao0", min_val=-5.0, max_val=5.0)
        try:
            ao_task.write(7.5, auto_start=True)
        except DaqError as e:
            out["over_range"] = daq_error(e)
    with task(channel, "ao") as ao_task, task(channel, "ai") as ai_task:
        ao_task.ao_channels.add_ao_voltage_chan("Dev1/ao0")
        ai_task.ai_channels.add_ai_voltage_chan("Dev1/ai0")
        ai_task.timing.cfg_samp_clk_timing(
            RATE, source="/Dev1/ao/SampleClock", sample_mode=AcquisitionType.CONTINUOUS
        )
        ai_task.start()  # armed: the AO never starts, its clock never ticks
        t0 = time.monotonic()
        try:
            ai_task.read(number_of_samples_per_channel=100, timeout=0.3)
        except DaqError as e:
            out["read_timeout"] = daq_error(e)
        out["read_timeout_waited_s"] = time.monotonic() - t0
    with task(channel, "bad") as bad:
        try:
            bad.ai_channels.add_ai_voltage_chan("Dev1/ai99")
        except DaqError as e:
            out["unknown_channel"] = daq_error(e)
        try:
            bad.ao_channels.add_ao_voltage_chan("Dev9/ao0")
        except DaqError as e:
            out["unknown_device"] = daq_error(e)
    return out


def unimplemented(channel) -> dict:
    with task(channel, "t") as t:
        try:
            t.ai_channels.add_ai_thrmcpl_chan("Dev1/ai3")
        except RpcError as e:
            ctx = e.__context__
            return {
                "type": type(e).__name__,
                "rpc_code": str(e.rpc_code),
                "message": str(e),
                "details": ctx.details() if isinstance(ctx, grpc.RpcError) else None,
            }
    return {"type": None}


def main() -> int:
    address, scenario = sys.argv[1], sys.argv[2]
    channel = grpc.insecure_channel(address)
    if scenario == "finite":
        result = finite(channel, sys.argv[3])
    else:
        result = {"stream": stream, "errors": errors, "unimplemented": unimplemented}[scenario](
            channel
        )
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
