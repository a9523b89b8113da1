"""The NI-DAQmx transport through the REAL nidaqmx library over REAL gRPC (simulated device).

The device is the project's ``nbvs sim-daq``.  Truths are its wiring, independent of the
transport: ai1 = ao0 looped back, delayed by the configured latency (``--latency-samples``)
on the same sample clock, the output before the generation held at 0 V.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from nbvs_ros.backends.hardware.faults import DaqFault
from nbvs_ros.backends.hardware.nidaqmx_io import DaqConfig, DaqTransport
from nbvs_ros.backends.hardware.streamer import BlockStreamer
from nbvs_ros.core.control.latency import estimate_latency, probe_signal
from tests.backends.simdaq_proc import start_sim_daq

pytest.importorskip("nidaqmx")
from nidaqmx.error_codes import DAQmxErrors  # noqa: E402

LATENCY = 5  # samples, the simulated board's AO -> ai1 delay


@pytest.fixture
def daq():
    dev = start_sim_daq("--latency-samples", str(LATENCY))
    try:
        yield dev
    finally:
        dev.stop()


def transport(daq, **kw) -> DaqTransport:
    return DaqTransport(DaqConfig(grpc_address=daq.address, **kw))


def test_latency_estimate_finds_a_known_delay_with_gain_and_offset():
    x = probe_signal(1000, 0.05, 100)
    for delay in (0, 1, 7, 40):
        y = -2.0 * np.concatenate((np.zeros(delay), x[: x.size - delay])) + 0.3
        lat = estimate_latency(x, y, 99)
        # a negative gain is no loopback: rho < 0 at every lag
        assert not lat.measured
        lat = estimate_latency(x, -y, 99)
        assert lat.samples == delay and lat.correlation > 0.999


def test_latency_probe_measures_the_boards_delay(daq):
    lat = transport(daq).measure_latency(0.05, 2000)
    assert lat.samples == LATENCY
    assert lat.correlation > 0.99


def test_blocks_stream_on_one_clock_and_ai_is_the_loopback_of_ao(daq):
    rate = 50e3
    t = transport(daq, sample_rate_Hz=rate, ai_channel="Dev1/ai1")
    streamer = BlockStreamer(t, prefill_blocks=3, ramp_s=0.01)
    streamer.begin()
    n, nblocks = 2500, 10
    k = np.arange(n * nblocks)
    ao = 2.0 * np.sin(2 * np.pi * 700.0 * k / rate) * np.hanning(k.size)  # ends at 0 V
    got = []
    for b in range(nblocks):
        got += streamer.feed(ao[b * n : (b + 1) * n], b, last=b == nblocks - 1)
    assert [tag for tag, _ in got] == list(range(nblocks))
    assert all(ai.size == n for _, ai in got)
    ai = np.concatenate([ai for _, ai in got])
    delayed = np.concatenate((np.zeros(LATENCY), ao))[: ao.size]
    np.testing.assert_array_equal(ai, delayed)
    assert not streamer.active and streamer.warnings == []
    assert daq.rpcs_equal("ClearTask", "CreateTask")  # every task cleared


def test_out_of_range_samples_are_refused_before_writing(daq):
    t = transport(daq, ao_max_V=5.0)
    streamer = BlockStreamer(t, prefill_blocks=2, ramp_s=0.01)
    streamer.begin()
    writes = daq.rpcs("WriteAnalogF64")
    with pytest.raises(DaqFault) as err:
        streamer.feed(np.array([0.0, 4.0, 5.5, 0.0]), 0, last=False)
    assert err.value.code == DAQmxErrors.INVALID_AO_DATA_WRITE.value == -200561
    assert err.value.channel == "Dev1/ao0"
    assert "ao_max_v" in str(err.value)
    assert daq.rpcs("WriteAnalogF64") == writes
    streamer.abort()


def test_a_dead_server_is_a_fault_naming_the_fix(daq):
    t = transport(daq)
    daq.kill()
    with pytest.raises(DaqFault) as err:
        t.open_run()
    assert err.value.code is None
    assert "UNAVAILABLE" in str(err.value) and daq.address in str(err.value)
    assert "\n" not in str(err.value)


def test_a_server_back_on_its_address_serves_the_next_run_at_once(daq):
    t = transport(daq)
    t.play_finite(np.zeros(64))
    daq.kill()
    with pytest.raises(DaqFault) as err:
        t.play_finite(np.zeros(64))
    assert "UNAVAILABLE" in str(err.value)
    # the board is back: no wait for gRPC's reconnect backoff of the dead channel
    back = start_sim_daq("--latency-samples", str(LATENCY), port=daq.port)
    try:
        time.sleep(1.5)  # the dead channel would be backing off now
        t0 = time.monotonic()
        ai = t.play_finite(np.full(64, 0.5), "Dev1/ai1")
        assert ai is not None and ai[-1] == 0.5
        assert time.monotonic() - t0 < 1.0
    finally:
        back.stop()


def test_bad_channel_is_the_daqmx_code_and_the_config_to_fix(daq):
    with pytest.raises(DaqFault) as err:
        transport(daq, ai_channel="Dev1/ai99").open_run()
    assert err.value.code == -200170 and err.value.channel == "Dev1/ai99"
    assert "config/daq_rig.yaml" in str(err.value)


def test_acquire_records_ai_alone_on_the_boards_clock_in_chunks(daq):
    """More samples than one read chunk; ai1 (the loopback) reads the held ao0 = 0 V, ai0
    the free lever of the default rig: 0.8174 k_B T / (K C_t^2) plus the runs' noise."""
    from nbvs_ros.backends.hardware.nidaqmx_io import ACQUIRE_CHUNK_SAMPLES

    rate, n = 250e3, 2 * ACQUIRE_CHUNK_SAMPLES + 1000
    loop = transport(daq, ai_channel="Dev1/ai1").acquire(rate, n)
    assert loop.shape == (n,) and not loop.any()
    v = transport(daq).acquire(rate, n)
    K, C, T, noise = 0.065, 85e-9, 298.15, 0.5e-3  # core.model.rig / PlantConfig defaults
    expect = 0.8174 * 1.380649e-23 * T / (K * C**2) + noise**2 * rate / 50e3
    assert abs(v.var() / expect - 1) < 0.06  # ~4 stderr of an SHO variance over n samples
