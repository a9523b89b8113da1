"""``nbvs sim-daq`` driven by the real nidaqmx library: a plain script, faults, the CLI.

Truths: the loopback is the AO delayed by the latency (exact); ai0 is a second run of
``core.physics.plant.PlantSimulator`` on the same piezo volts in this process; the error codes are
the library's ``DAQmxErrors`` values.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("nidaqmx")

from nbvs_ros.core.physics.plant import PlantConfig, PlantSimulator  # noqa: E402
from nbvs_ros.procs import with_default_sigint  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
CLIENT = Path(__file__).with_name("nidaqmx_plain_client.py")
PY = sys.executable
pytestmark = [pytest.mark.late_lane, pytest.mark.daq]


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


@contextlib.contextmanager
def sim_daq(*flags: str):
    """Start ``nbvs sim-daq --port 0 FLAGS`` (this worktree's code); yield (address, proc)."""
    proc = subprocess.Popen(  # SIGINT at its default, as in a foreground terminal
        with_default_sigint([PY, "-m", "nbvs_ros.cli", "sim-daq", "--port", "0", *flags]),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
        cwd=REPO,
    )
    try:
        line = proc.stdout.readline() if proc.stdout else ""
        assert line.startswith("sim-daq: listening on 127.0.0.1:"), (line, proc.poll())
        yield line.split(" on ", 1)[1].strip(), proc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)


def _client(address: str, scenario: str, *extra: str) -> dict:
    # the plain script runs with no project path: only nidaqmx, grpc and numpy
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run(
        [PY, str(CLIENT), address, scenario, *extra],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
        cwd="/",
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_plain_nidaqmx_script_finite_ao_ai_on_the_ao_clock(tmp_path):
    latency, gain = 4, 12.0
    npz = tmp_path / "finite.npz"
    with sim_daq("--noise-v-rms", "0", "--latency-samples", str(latency),
                 "--amplifier-gain", str(gain)) as (address, _):  # fmt: skip
        info = _client(address, "finite", str(npz))
    assert info["written"] == info["generated"] == 1000
    assert info["ai_shape"] == [2, 1000]
    assert info["samp_clk_src"] == "/Dev1/ao/SampleClock"
    data = np.load(npz)
    ao, ai = data["ao"], data["ai"]
    # before the generation the output held 0 V: the inputs see it for `latency` ticks
    delayed = np.concatenate([np.zeros(latency), ao])[: ao.size]
    np.testing.assert_array_equal(ai[1], delayed)
    expect = PlantSimulator(PlantConfig(noise_V_rms=0.0)).process(gain * delayed)
    assert np.max(np.abs(ai[0] - expect)) < 1e-9
    assert np.ptp(expect) > 1e-3  # the plant really responded


def test_continuous_stream_then_underflow_when_writing_stops():
    with sim_daq("--realtime") as (address, _):
        r = _client(address, "stream")
    assert r["blocks"] == 20 and r["loopback_err"] == 0.0
    assert 1.9 < r["elapsed_s"] < 3.0  # realtime: 100 000 samples at 50 kHz
    for key in ("after_stop", "stop"):
        assert r[key]["code"] == -200290, r
    # generation stopped where the written samples ran out: 22 blocks of 5000
    assert r["generated"] == 22 * 5000


def test_errors_through_the_library_name_code_and_channel():
    from nidaqmx.error_codes import DAQmxErrors

    with sim_daq() as (address, _):
        r = _client(address, "errors")
    over = r["over_range"]
    assert over["code"] == DAQmxErrors.INVALID_AO_DATA_WRITE.value == -200561
    assert over["type"] == "DaqWriteError" and "Channel Name: Dev1/ao0" in over["message"]
    timeout = r["read_timeout"]
    assert timeout["code"] == DAQmxErrors.SAMPLES_NOT_YET_AVAILABLE.value
    assert timeout["type"] == "DaqReadError" and timeout["samps_read"] == 0
    assert "Channel Name: Dev1/ai0" in timeout["message"]
    assert 0.29 < r["read_timeout_waited_s"] < 2.0
    chan = r["unknown_channel"]
    assert chan["code"] == DAQmxErrors.PHYSICAL_CHAN_DOES_NOT_EXIST.value
    assert "Dev1/ai99" in chan["message"]
    dev = r["unknown_device"]
    assert dev["code"] == DAQmxErrors.INVALID_DEVICE_ID.value and "Dev9" in dev["message"]


def test_unimplemented_rpc_is_named():
    with sim_daq() as (address, proc):
        r = _client(address, "unimplemented")
    assert r["type"] == "RpcError" and r["rpc_code"] == "StatusCode.UNIMPLEMENTED"
    assert "CreateAIThrmcplChan" in r["details"]


def test_exit_fault_kills_the_server_mid_run():
    import grpc
    import nidaqmx
    from nidaqmx.constants import AcquisitionType, RegenerationMode
    from nidaqmx.errors import RpcError

    with sim_daq("--exit-after-samples", "3000") as (address, proc):
        ch = grpc.insecure_channel(address)
        opts = nidaqmx.GrpcSessionOptions(ch, "ao")
        with pytest.raises(RpcError) as err, nidaqmx.Task("ao", grpc_options=opts) as ao:
            ao.ao_channels.add_ao_voltage_chan("Dev1/ao0")
            ao.timing.cfg_samp_clk_timing(50e3, sample_mode=AcquisitionType.CONTINUOUS)
            ao.out_stream.regen_mode = RegenerationMode.DONT_ALLOW_REGENERATION
            ao.out_stream.output_buf_size = 2000
            ao.write(np.zeros(2000), auto_start=True)
            for _ in range(5):
                ao.write(np.zeros(1000), timeout=2.0)
        assert proc.wait(10) == 3
        assert "exiting after 3000" in proc.stderr.read()
    assert err.value.rpc_code in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.UNKNOWN)


@pytest.mark.parametrize(
    "flags, needle",
    [
        (["--port", "70000"], "--port"),
        (["--fault", "bogus@1"], "bad fault 'bogus@1'"),
        (["--fault", "underflow"], "bad fault"),
        (["--latency-samples", "-1"], "--latency-samples"),
        (["--rig-file", "/nonexistent/rig.yaml"], "rig.yaml"),
        (["--amplifier-gain", "nan"], "--amplifier-gain"),
    ],
)
def test_bad_flags_one_line_exit_2(flags, needle):
    out = subprocess.run(
        [PY, "-m", "nbvs_ros.cli", "sim-daq", *flags],
        capture_output=True,
        text=True,
        timeout=60,
        env=_env(),
        cwd=REPO,
    )
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], out.stderr
    assert "Traceback" not in out.stderr and out.stdout == ""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_stops_cleanly(sig):
    with sim_daq() as (_, proc):
        proc.send_signal(sig)
        t0 = time.monotonic()
        assert proc.wait(10) == 0
        assert time.monotonic() - t0 < 5.0
        err = proc.stderr.read() if proc.stderr else ""
    assert "Traceback" not in err, err


_BLOCKED_READ = """
import sys, grpc, nidaqmx
from nidaqmx.constants import AcquisitionType
name = sys.argv[3]  # one task per client: the same name would attach to another's task
opts = nidaqmx.GrpcSessionOptions(grpc.insecure_channel(sys.argv[1]), name)
with nidaqmx.Task(name, grpc_options=opts) as ai:
    ai.ai_channels.add_ai_voltage_chan("Dev1/ai0")
    ai.timing.cfg_samp_clk_timing(
        1000.0, source="/Dev1/ao/SampleClock", sample_mode=AcquisitionType.CONTINUOUS
    )
    ai.start()
    print("reading", flush=True)
    ai.read(10, timeout=float(sys.argv[2]))  # nothing clocks it: blocks
"""


def _blocked_reader(address: str, timeout: str) -> subprocess.Popen:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    _blocked_reader.n = getattr(_blocked_reader, "n", 0) + 1  # type: ignore[attr-defined]
    name = f"ai{_blocked_reader.n}"  # type: ignore[attr-defined]
    proc = subprocess.Popen(
        [PY, "-c", _BLOCKED_READ, address, timeout, name],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd="/",
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == "reading"
    return proc


def test_sigterm_with_a_client_blocked_in_an_infinite_read_still_exits():
    """Hostile-review finding: a read with timeout -1 (legal) held a server thread, so
    SIGTERM left the server running.  Now every blocked call ends and the server exits."""
    with sim_daq() as (address, proc):
        reader = _blocked_reader(address, "-1")
        try:
            time.sleep(0.5)
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(10) == 0
        finally:
            reader.kill()
            reader.wait(10)


def test_abandoned_infinite_reads_do_not_wedge_the_server():
    """Dead clients blocked in infinite reads release their server threads: two rounds of
    12 (together more than the server's 16 threads), then a whole scenario is still served."""
    with sim_daq() as (address, _proc):
        for _round in range(2):
            readers = [_blocked_reader(address, "-1") for _ in range(12)]
            for r in readers:
                r.kill()
                r.wait(10)
            time.sleep(1.0)
        result = _client(address, "errors")  # a whole scenario of the plain script
    assert result


def test_nan_timeout_is_refused_not_an_infinite_wait():
    with sim_daq() as (address, _proc):
        reader = _blocked_reader(address, "nan")
        try:
            out, err = reader.communicate(timeout=20)
        finally:
            reader.kill()
    assert reader.returncode != 0 and "-200077" in err, err


def test_a_taken_port_is_refused():
    with sim_daq() as (address, _proc):
        port = address.rsplit(":", 1)[1]
        out = subprocess.run(
            [PY, "-m", "nbvs_ros.cli", "sim-daq", "--port", port],
            capture_output=True,
            text=True,
            timeout=60,
            env=_env(),
            cwd=REPO,
        )
    assert out.returncode == 2 and "cannot listen" in out.stderr, out.stderr
