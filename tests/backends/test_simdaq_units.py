"""The simulated device in-process: codes, RPC coverage, stage wiring, clocking, faults.

The server runs in this process (``serve``) and is driven through the real nidaqmx library
or a raw gRPC stub; truths are the library's enums, a second plant run, and counting.
"""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

nidaqmx = pytest.importorskip("nidaqmx")

import grpc  # noqa: E402
from nidaqmx.constants import AcquisitionType, RegenerationMode  # noqa: E402
from nidaqmx.error_codes import DAQmxErrors  # noqa: E402
from nidaqmx.errors import DaqError  # noqa: E402

from nbvs_ros.backends.simdaq import (  # noqa: E402
    CODES,
    FaultPlan,
    FaultSpecError,
    ServerOptions,
    Wiring,
    parse_fault,
    serve,
)
from nbvs_ros.backends.simdaq.servicer import ALL_RPCS, IMPLEMENTED  # noqa: E402
from nbvs_ros.core.physics.plant import PlantConfig, PlantSimulator  # noqa: E402

RATE = 50_000.0


@contextlib.contextmanager
def server(**kw):
    srv, port, device = serve(ServerOptions(**kw))
    ch = grpc.insecure_channel(f"127.0.0.1:{port}")
    try:
        yield ch, device
    finally:
        ch.close()
        srv.stop(None)


def task(ch, name):
    return nidaqmx.Task(name, grpc_options=nidaqmx.GrpcSessionOptions(ch, name))


def test_error_codes_are_the_librarys():
    """Every DAQmx error the simulator raises (each ``DaqmxError("<name>"`` in its source)
    has NI's message and goes on the wire with the library's code for that name."""
    import re
    from pathlib import Path

    from nbvs_ros.backends import simdaq
    from nbvs_ros.backends.simdaq.errors import DaqmxError, error_string

    raised: set[str] = set()
    for path in Path(simdaq.__file__).parent.glob("*.py"):
        raised |= set(re.findall(r'DaqmxError\(\s*"([A-Z_0-9]+)"', path.read_text()))
    assert len(raised) >= 20 and raised <= set(CODES)
    for name in raised:
        err = DaqmxError(name)
        assert err.code == DAQmxErrors[name].value < 0, name
        assert ("ni-error", str(DAQmxErrors[name].value)) in err.trailing_metadata()
        assert error_string(DAQmxErrors[name].value) == str(err)
    for name, code in CODES.items():
        assert DAQmxErrors[name].value == code, name


def test_every_rpc_not_implemented_answers_unimplemented_with_its_name():
    from nidaqmx._stubs import nidaqmx_pb2 as pb
    from nidaqmx._stubs import nidaqmx_pb2_grpc as pb_grpc

    assert len(ALL_RPCS) == 451 and 60 < len(IMPLEMENTED) < 200
    service = pb.DESCRIPTOR.services_by_name["NiDAQmx"]
    with server() as (ch, _):
        stub = pb_grpc.NiDAQmxStub(ch)
        for m in service.methods:
            if m.name in IMPLEMENTED or m.client_streaming:
                continue
            request = getattr(pb, m.input_type.name)()
            with pytest.raises(grpc.RpcError) as err:
                call = getattr(stub, m.name)(request, timeout=5)
                if m.server_streaming:
                    next(iter(call))
            assert err.value.code() == grpc.StatusCode.UNIMPLEMENTED, m.name
            assert m.name in err.value.details()


def test_parse_fault():
    assert parse_fault("underflow@5000") == ("underflow", 5000)
    assert FaultPlan.from_specs(["overflow@1"], 7).at == {"overflow": 1, "exit": 7}
    for bad in ("underflow", "x@1", "exit@-1", "exit@1.5"):
        with pytest.raises(FaultSpecError):
            parse_fault(bad)


def _ao_ai(ch, n_chan_ao=1, mode=AcquisitionType.FINITE, n=1000):
    ao = task(ch, "ao")
    ai = task(ch, "ai")
    ao.ao_channels.add_ao_voltage_chan(f"Dev1/ao0:{n_chan_ao - 1}" if n_chan_ao > 1 else "Dev1/ao0")
    ai.ai_channels.add_ai_voltage_chan("Dev1/ai0:1")
    ao.timing.cfg_samp_clk_timing(RATE, sample_mode=mode, samps_per_chan=n)
    ai.timing.cfg_samp_clk_timing(
        RATE, source="/Dev1/ao/SampleClock", sample_mode=mode, samps_per_chan=n
    )
    return ao, ai


def test_stage_input_on_ao1_switches_to_the_hard_reference():
    """ao1 at 6 V = 6 mm >= 2.5 mm: the plant follows the hard reference from that tick on."""
    n, switch, latency = 1000, 400, 3
    wiring = Wiring(plant=PlantConfig(noise_V_rms=0.0), latency_samples=latency)
    with server(wiring=wiring) as (ch, _):
        ao, ai = _ao_ai(ch, n_chan_ao=2, n=n)
        with ao, ai:
            drive = 1.5 + 0.3 * np.sin(np.arange(n) / 20.0)
            stage = np.where(np.arange(n) >= switch, 6.0, 0.0)
            ao.write(np.vstack([drive, stage]))
            ai.start()
            ao.start()
            data = np.asarray(ai.read(n, timeout=10.0))
    u = np.concatenate([np.zeros(latency), drive])[:n]
    plant = PlantSimulator(PlantConfig(noise_V_rms=0.0), "soft")
    k = switch + latency
    first = plant.process(15.0 * u[:k])
    plant.select_surface("hard")
    expect = np.concatenate([first, plant.process(15.0 * u[k:])])
    assert np.max(np.abs(data[0] - expect)) < 1e-12
    # the hard reference deflects by the full base travel: far more than the soft sample
    assert abs(expect[-1]) > 2 * abs(first[-1])


def test_without_realtime_ai_never_gets_ahead_of_the_written_ao():
    with server() as (ch, _):
        ao, ai = _ao_ai(ch, mode=AcquisitionType.CONTINUOUS)
        with ao, ai:
            ao.out_stream.regen_mode = RegenerationMode.DONT_ALLOW_REGENERATION
            ao.out_stream.output_buf_size = 10_000
            ao.write(np.zeros(3000))
            ai.start()
            ao.start()
            assert ai.in_stream.avail_samp_per_chan == 3000
            with pytest.raises(DaqError) as err:
                ai.read(3001, timeout=0.2)
            assert err.value.error_code == DAQmxErrors.SAMPLES_NOT_YET_AVAILABLE.value
            ao.write(np.ones(500))
            assert ai.in_stream.avail_samp_per_chan == 500  # 3000 consumed by the timeout


@pytest.mark.parametrize(
    "fault, code",
    [
        ("underflow@2500", DAQmxErrors.GEN_STOPPED_TO_PREVENT_REGEN_OF_OLD_SAMPLES),
        ("read-timeout@2500", DAQmxErrors.SAMPLES_NOT_YET_AVAILABLE),
        ("overflow@2500", DAQmxErrors.SAMPLES_NO_LONGER_AVAILABLE),
    ],
)
def test_fault_flags_raise_the_drivers_codes(fault, code):
    with server(faults=FaultPlan.from_specs([fault])) as (ch, _):
        ao, ai = _ao_ai(ch, mode=AcquisitionType.CONTINUOUS)
        with ao, ai:
            ao.out_stream.regen_mode = RegenerationMode.DONT_ALLOW_REGENERATION
            ao.out_stream.output_buf_size = 20_000
            ao.write(np.zeros(2000))
            ai.start()
            ao.start()
            ai.read(2000, timeout=1.0)  # before the fault: fine
            with pytest.raises(DaqError) as err:
                ao.write(np.zeros(2000))  # the fault fires at sample 2500 of these
                if fault.startswith("underflow"):
                    ao.write(np.zeros(10))  # reported on the AO task, as DAQmx does
                else:
                    ai.read(2000, timeout=0.3)
            assert err.value.error_code == code.value


def test_realtime_overflow_when_ai_is_not_read():
    with server(realtime=True) as (ch, _):
        ai = task(ch, "ai")
        with ai:
            ai.ai_channels.add_ai_voltage_chan("Dev1/ai0")
            ai.timing.cfg_samp_clk_timing(RATE, sample_mode=AcquisitionType.CONTINUOUS)
            ai.in_stream.input_buf_size = 1000
            ai.start()
            import time

            time.sleep(0.1)  # 5000 samples into a 1000-sample buffer
            with pytest.raises(DaqError) as err:
                ai.read(100, timeout=1.0)
            assert err.value.error_code == DAQmxErrors.SAMPLES_NO_LONGER_AVAILABLE.value


def test_ranges_and_rates_are_checked():
    with server() as (ch, _):
        with task(ch, "ao") as ao:
            with pytest.raises(DaqError) as err:
                ao.ao_channels.add_ao_voltage_chan("Dev1/ao0", min_val=-10, max_val=12)
            assert err.value.error_code == DAQmxErrors.INVALID_ATTRIBUTE_VALUE.value
            ao.ao_channels.add_ao_voltage_chan("Dev1/ao0")
            ao.timing.cfg_samp_clk_timing(
                5e6, sample_mode=AcquisitionType.FINITE, samps_per_chan=10
            )
            ao.write(np.zeros(10))
            with pytest.raises(DaqError) as err:
                ao.start()
            assert "SampClk_Rate" in str(err.value)
