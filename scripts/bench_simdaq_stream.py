#!/usr/bin/env python
"""Benchmark AO+AI streaming through ``nbvs sim-daq --realtime`` with the real nidaqmx library.

Per rate (default 50 kHz, 200 kHz, 500 kHz; a few seconds each): continuous AO on ao0
(regeneration off) and AI on ai0:1 clocked by /Dev1/ao/SampleClock, default buffer sizes
(the AO buffer is the first write: 2 blocks; the AI buffer is DAQmx's default by rate),
blocks of ``--block-s`` (0.1 s) written and read by the stream writer/reader.  Prints
samples written/read, underflows (-200290), lost samples (overflow -200279 or samples
generated but never read),
the loopback check and the CPU time of the client and of the server.

Run: ``.venv/bin/python scripts/bench_simdaq_stream.py [--seconds S] [--rates 50e3,200e3]``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def server_cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run_rate(channel, rate: float, seconds: float, block_s: float) -> dict:
    # optional 'daq' extra
    import nidaqmx  # noqa: PLC0415
    from nidaqmx.constants import AcquisitionType, RegenerationMode  # noqa: PLC0415
    from nidaqmx.errors import DaqError  # noqa: PLC0415
    from nidaqmx.stream_readers import AnalogMultiChannelReader  # noqa: PLC0415
    from nidaqmx.stream_writers import AnalogSingleChannelWriter  # noqa: PLC0415

    block = int(rate * block_s)
    n_blocks = int(round(seconds * rate / block))
    res = {"rate": rate, "written": 0, "read": 0, "underflows": 0, "lost": 0, "err": ""}
    opts = lambda n: nidaqmx.GrpcSessionOptions(channel, n)  # noqa: E731
    with (
        nidaqmx.Task("ao", grpc_options=opts("ao")) as ao,
        nidaqmx.Task("ai", grpc_options=opts("ai")) as ai,
    ):
        ao.ao_channels.add_ao_voltage_chan("Dev1/ao0")
        ai.ai_channels.add_ai_voltage_chan("Dev1/ai0:1")
        ao.timing.cfg_samp_clk_timing(rate, sample_mode=AcquisitionType.CONTINUOUS)
        ai.timing.cfg_samp_clk_timing(
            rate, source="/Dev1/ao/SampleClock", sample_mode=AcquisitionType.CONTINUOUS
        )
        ao.out_stream.regen_mode = RegenerationMode.DONT_ALLOW_REGENERATION
        writer = AnalogSingleChannelWriter(ao.out_stream)
        reader = AnalogMultiChannelReader(ai.in_stream)
        k = np.arange(block)
        wave = lambda i: 0.1 + 0.05 * np.sin(2 * np.pi * (i * block + k) / 97.0)  # noqa: E731
        writer.write_many_sample(np.concatenate([wave(0), wave(1)]))
        res["written"] = 2 * block
        buf = np.zeros((2, block))
        worst = 0.0
        ai.start()
        ao.start()
        try:
            for i in range(n_blocks):
                writer.write_many_sample(wave(i + 2), timeout=5.0)
                res["written"] += block
                reader.read_many_sample(buf, block, timeout=5.0)
                res["read"] += block
                worst = max(worst, float(np.max(np.abs(buf[1, 3:] - wave(i)[:-3]))))
        except DaqError as e:
            res["err"] = f"{e.error_code}"
            if e.error_code == -200290:
                res["underflows"] += 1
        try:
            generated = ao.out_stream.total_samp_per_chan_generated
        except DaqError as e:
            res["underflows"] += int(e.error_code == -200290)
            generated = res["written"]
        res["lost"] = max(0, min(generated, res["written"] - 2 * block) - res["read"])
        res["loopback_err"] = worst
        try:
            ao.stop()
        except DaqError as e:
            res["underflows"] += int(e.error_code == -200290 and not res["err"])
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--rates", default="50e3,200e3,500e3")
    ap.add_argument("--block-s", type=float, default=0.1, help="block length (s)")
    args = ap.parse_args()
    import grpc  # noqa: PLC0415 - grpcio, from the optional 'daq' extra

    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(
        [sys.executable, "-m", "nbvs_ros.cli", "sim-daq", "--port", "0", "--realtime"],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        line = proc.stdout.readline() if proc.stdout else ""
        address = line.split(" on ", 1)[1].strip()
        channel = grpc.insecure_channel(address)
        print(
            f"nbvs sim-daq --realtime at {address}; {args.seconds:g} s per rate, "
            f"{args.block_s:g} s blocks"
        )
        print(
            f"{'rate':>9} {'written':>9} {'read':>9} {'underflows':>10} {'lost':>6} "
            f"{'loopback':>8} {'client CPU':>10} {'server CPU':>10} {'wall':>6}  error"
        )
        for rate in (float(r) for r in args.rates.split(",")):
            c0, s0, w0 = time.process_time(), server_cpu_s(proc.pid), time.monotonic()
            r = run_rate(channel, rate, args.seconds, args.block_s)
            c1, s1, w1 = time.process_time(), server_cpu_s(proc.pid), time.monotonic()
            print(
                f"{rate / 1e3:7.0f}k {r['written']:9d} {r['read']:9d} {r['underflows']:10d} "
                f"{r['lost']:6d} {r['loopback_err']:8.1g} {c1 - c0:9.2f}s {s1 - s0:9.2f}s "
                f"{w1 - w0:5.2f}s  {r['err'] or '-'}",
                flush=True,
            )
    finally:
        proc.terminate()
        proc.wait(10)
    return 0


if __name__ == "__main__":
    sys.exit(main())
