"""The simulated board's AI-only record and stage z input, through the real nidaqmx library.

An AI task on the board's own clock (finite, not the AO's) records the plant at rest.
Truths are closed forms: white noise of the runs' density (rms sigma sqrt(f_AI / f_plant)),
the free lever's mean-square photodiode signal 0.8174 k_B T / (K C_t^2) (Butt & Jaschke
1995, the literature constant, not the code's), and the rigid hard reference deflecting by
the full base travel z - gap once the stage z closes the start gap.  The z moves are made
by the xy_stage daq backend's own code (:class:`~nbvs_ros.backends.hardware.stage.DaqStage`).
"""

from __future__ import annotations

import contextlib
import math

import numpy as np
import pytest

nidaqmx = pytest.importorskip("nidaqmx")

import grpc  # noqa: E402
from nidaqmx.constants import AcquisitionType  # noqa: E402
from nidaqmx.error_codes import DAQmxErrors  # noqa: E402
from nidaqmx.errors import DaqError  # noqa: E402

from nbvs_ros.backends.hardware.stage import DaqStage, DaqStageConfig  # noqa: E402
from nbvs_ros.backends.simdaq import ServerOptions, Wiring, serve  # noqa: E402
from nbvs_ros.backends.simdaq.clock import MAX_RECORD_SAMPLES  # noqa: E402
from nbvs_ros.core.model.rig import Calibration  # noqa: E402
from nbvs_ros.core.physics.at_rest import AtRest  # noqa: E402
from nbvs_ros.core.physics.plant import PlantConfig  # noqa: E402

K_B = 1.380649e-23  # J/K (SI, exact)
BUTT_JASCHKE = 0.8174  # mode-1 optical-lever factor of a clamped-free beam
PLANT_RATE = 50e3
NOISE = 0.5e-3  # V rms per plant sample
GAP = 1e-6  # the rig's start gap (surface_position_m)


@contextlib.contextmanager
def board(**wiring):
    srv, port, device = serve(ServerOptions(wiring=Wiring(**wiring)))
    ch = grpc.insecure_channel(f"127.0.0.1:{port}")
    try:
        yield ch, f"127.0.0.1:{port}", device
    finally:
        ch.close()
        srv.stop(None)


def record(ch, rate_Hz: float, n: int, chan: str = "Dev1/ai0") -> np.ndarray:
    """n samples of ``chan`` from a finite AI task on the board's onboard clock."""
    with nidaqmx.Task("rec", grpc_options=nidaqmx.GrpcSessionOptions(ch, "rec")) as ai:
        ai.ai_channels.add_ai_voltage_chan(chan)
        ai.timing.cfg_samp_clk_timing(rate_Hz, sample_mode=AcquisitionType.FINITE, samps_per_chan=n)
        return np.asarray(ai.read(n, timeout=30.0), dtype=float)


def write_on_demand(ch, chan: str, volts: float) -> None:
    with nidaqmx.Task("pin", grpc_options=nidaqmx.GrpcSessionOptions(ch, "pin")) as ao:
        ao.ao_channels.add_ao_voltage_chan(chan)
        ao.write(volts, auto_start=True)
        ao.stop()


def plant(**kw) -> PlantConfig:
    return PlantConfig(sample_rate_Hz=PLANT_RATE, noise_V_rms=NOISE, seed=7, **kw)


@pytest.mark.parametrize("rate_Hz", [10e3, 250e3])
def test_record_noise_has_the_runs_density_at_any_ai_rate(rate_Hz):
    # a lever at 1 mK: its thermal signal (~1e-11 V^2) is far below the noise (>= 5e-8 V^2)
    n = 200_000
    with board(plant=plant(), at_rest=AtRest(temperature_K=1e-3)) as (ch, _, _):
        v = record(ch, rate_Hz, n)
    var = NOISE**2 * rate_Hz / PLANT_RATE  # the same one-sided density 2 sigma^2 / f_plant
    assert v.size == n
    assert abs(v.var() / var - 1) < 5 * math.sqrt(2 / n)
    assert abs(v.mean()) < 5 * math.sqrt(var / n)  # tip at rest at the contact point, F = 0
    # white at the AI rate (not held between plant samples)
    rho1 = np.corrcoef(v[:-1], v[1:])[0, 1]
    assert abs(rho1) < 5 / math.sqrt(n)


def test_free_lever_record_has_the_thermal_variance_plus_noise():
    K, C, f0, Q, T = 0.08, 70e-9, 30e3, 20.0, 298.15
    rate, n = 250e3, 500_000
    cfg = plant(calibration=Calibration(K, C), surface_position_m=GAP)
    lever = AtRest(cantilever_resonance_Hz=f0, cantilever_quality_factor=Q, temperature_K=T)
    with board(plant=cfg, at_rest=lever) as (ch, _, _):
        v = record(ch, rate, n)
    expect = BUTT_JASCHKE * K_B * T / (K * C**2) + NOISE**2 * rate / PLANT_RATE
    # SHO: sum_k rho_k^2 ~ f_s Q / w0, so the variance's relative stderr ~ sqrt(2 f_s Q / (w0 n))
    rel = math.sqrt(2 * rate * Q / (2 * math.pi * f0) / n)
    assert abs(v.var() / expect - 1) < 4 * rel
    # and it is the lever, not noise: the PSD peaks at the resonance
    spec = np.abs(np.fft.rfft(v[: 1 << 18])) ** 2
    f = np.fft.rfftfreq(1 << 18, 1 / rate)
    smooth = np.convolve(spec, np.ones(256) / 256, mode="same")
    assert abs(f[np.argmax(smooth[f > 1e3]) + np.searchsorted(f, 1e3, "right")] - f0) < 2e3


def test_stage_z_on_ao2_closes_the_gap_without_a_reset():
    """Rigid hard reference (ao1 = 5 V = 5 mm): deflection = max(0, z - gap) / C_t."""
    C = 85e-9
    cfg = PlantConfig(sample_rate_Hz=PLANT_RATE, noise_V_rms=0.0, surface_position_m=GAP)
    with board(plant=cfg, at_rest=AtRest(temperature_K=1e-3)) as (ch, address, device):
        write_on_demand(ch, "Dev1/ao1", 5.0)
        stage = DaqStage(DaqStageConfig(grpc_address=address, z_channel="Dev1/ao2"))
        z = 0.0
        means = {}
        for target in (0.5e-6, 1.2e-6, 0.7e-6):
            stage.move_z(z, target, 20e-6)  # xy_stage's static ramp, 10 um/V
            z = target
            means[target] = record(ch, 50e3, 2000).mean()
        ramp_n = device.chain.plant.sample_index
    # a free tip at 1 mK: ~3e-6 V rms of thermal motion
    assert abs(means[0.5e-6]) < 1e-4
    assert means[1.2e-6] == pytest.approx((1.2e-6 - GAP) / C, rel=1e-6)
    assert abs(means[0.7e-6]) < 1e-4
    # a z move never reset the plant: its sample count ran on through all three records
    assert ramp_n >= 3 * 2001


def _vdw_deflection_m(gap_m: float, h: float, r: float, k: float) -> float:
    """The stable root of K d = -H R / (6 (g + d)^2) as a cubic in t = -d / g (numpy)."""
    roots = np.roots([1.0, -2.0, 1.0, -h * r / (6 * k * gap_m**3)])
    return -min(x.real for x in roots if abs(x.imag) < 1e-12 and 0 < x.real < 1 / 3) * gap_m


def test_a_free_tip_feels_the_vdw_pull_and_snaps_in_inside_the_snap_in_gap():
    """The Hamaker option of the board's record at rest (sim_plant's): the static pull
    K d = -H R / (6 (g + d)^2) at the gap g, and inside (9 H R / (8 K))^(1/3) the tip pulled
    onto the surface (d = -g), with no thermal motion left."""
    H, K, C, R = 1e-19, 0.08, 70e-9, 57e-9  # J, N/m, m/V, m (the default paraboloid)
    gap_star = (9 * H * R / (8 * K)) ** (1 / 3)
    cold = AtRest(temperature_K=1e-12, hamaker_constant_J=H)
    means = {}
    for gap in (20e-9, 0.9 * gap_star):
        cfg = PlantConfig(
            sample_rate_Hz=PLANT_RATE, noise_V_rms=0.0, surface_position_m=gap,
            calibration=Calibration(K, C),
        )  # fmt: skip
        with board(plant=cfg, at_rest=cold) as (ch, _, _):
            means[gap] = record(ch, 50e3, 2000)
    assert means[20e-9].mean() == pytest.approx(_vdw_deflection_m(20e-9, H, R, K) / C, rel=1e-6)
    np.testing.assert_allclose(means[0.9 * gap_star], -0.9 * gap_star / C, rtol=1e-9)


def test_a_record_beyond_the_boards_memory_is_refused_with_the_drivers_code():
    with board(plant=plant()) as (ch, _, _):
        with nidaqmx.Task("big", grpc_options=nidaqmx.GrpcSessionOptions(ch, "big")) as ai:
            ai.ai_channels.add_ai_voltage_chan("Dev1/ai0")
            ai.timing.cfg_samp_clk_timing(
                1e6, sample_mode=AcquisitionType.FINITE, samps_per_chan=MAX_RECORD_SAMPLES + 1
            )
            with pytest.raises(DaqError) as err:
                ai.start()
    assert err.value.error_code == DAQmxErrors.INVALID_ATTRIBUTE_VALUE.value
    assert "SampPerChan" in str(err.value)


def test_ai1_of_a_record_is_the_held_ao0():
    with board(plant=plant()) as (ch, _, _):
        write_on_demand(ch, "Dev1/ao0", 0.25)
        with nidaqmx.Task("rec", grpc_options=nidaqmx.GrpcSessionOptions(ch, "rec")) as ai:
            ai.ai_channels.add_ai_voltage_chan("Dev1/ai0:1")
            ai.timing.cfg_samp_clk_timing(
                20e3, sample_mode=AcquisitionType.FINITE, samps_per_chan=500
            )
            data = np.asarray(ai.read(500, timeout=10.0))
    np.testing.assert_array_equal(data[1], np.full(500, 0.25))


def test_rig_file_gives_the_board_its_lever(tmp_path):
    import argparse

    from nbvs_ros.commands import simdaq

    rig = tmp_path / "rig.yaml"
    rig.write_text(
        "cantilever: {spring_constant_N_per_m: 0.08, resonance_Hz: 45.0e3, "
        "quality_factor: 7.0}\nenvironment: {temperature_K: 310.0}\n"
        "approach: {start_gap_m: 2.0e-6, hamaker_constant_J: 1.0e-19}\n"
    )
    parser = argparse.ArgumentParser()
    simdaq.register(parser.add_subparsers())
    w = simdaq._options(parser.parse_args(["sim-daq", "--rig-file", str(rig)])).wiring
    lever = w.lever()
    assert (lever.spring_constant_N_per_m, lever.resonance_Hz) == (0.08, 45e3)
    assert (lever.quality_factor, lever.temperature_K) == (7.0, 310.0)
    assert w.plant.surface_position_m == 2e-6 and w.stage_z_gain_m_per_V == 10e-6
    assert w.at_rest.hamaker_constant_J == 1e-19  # the rig file's vdW pull, as sim_plant's
