"""PlantSimulator: streaming bit-identity, noise, surfaces, steady state, config errors."""

from __future__ import annotations

import numpy as np
import pytest

from nbvs_ros.core.model.prony import PronySeries
from nbvs_ros.core.physics.plant import PlantConfig, PlantSimulator, simulate_run

FS = 50_000.0


def drive(n: int, seed: int = 0) -> np.ndarray:
    """Preload 20 V plus periodic band-limited (4.5 kHz) noise of 2.5 V rms."""
    X = np.fft.rfft(np.random.default_rng(seed).standard_normal(n))
    X[np.fft.rfftfreq(n, 1 / FS) > 4500.0] = 0
    X[0] = 0
    x = np.fft.irfft(X, n)
    return 20.0 + 2.5 * x / x.std()


def test_block_streaming_is_bit_identical() -> None:
    u = np.concatenate([np.linspace(0, 20, 5000), drive(295_000)])  # 6 s
    one = PlantSimulator(PlantConfig(), "soft").process(u, return_internals=True)
    plant = PlantSimulator(PlantConfig(), "soft")
    blocks = [plant.process(u[i : i + 5000], return_internals=True) for i in range(0, u.size, 5000)]
    assert plant.sample_index == u.size
    for name in ("photodiode_V", "z_piezo_m", "deflection_m", "force_N", "indentation_m"):
        joined = np.concatenate([getattr(b, name) for b in blocks])
        assert np.array_equal(joined, getattr(one, name)), name


def test_uneven_blocks_and_plain_output() -> None:
    u = drive(20_000, 2)
    whole = PlantSimulator(PlantConfig(), "hard").process(u)
    plant = PlantSimulator(PlantConfig(), "hard")
    cuts = [0, 1, 7, 4000, 4001, 13_333, 20_000]
    parts = [plant.process(u[a:b]) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
    assert np.array_equal(np.concatenate(parts), whole)
    assert plant.process(np.zeros(0)).size == 0


def test_noise_rms_and_photodiode_scaling() -> None:
    plant = PlantSimulator(PlantConfig(noise_V_rms=0.5e-3, surface_position_m=1.0), "hard")
    v = plant.process(np.zeros(300_000))
    assert np.std(v) == pytest.approx(0.5e-3, rel=0.01)
    assert abs(np.mean(v)) < 5 * 0.5e-3 / np.sqrt(v.size)
    quiet = PlantSimulator(PlantConfig(noise_V_rms=0.0), "soft")
    blk = quiet.process(drive(10_000), return_internals=True)
    np.testing.assert_allclose(blk.photodiode_V, blk.deflection_m / 85e-9, rtol=1e-15)


def test_seeded_noise_is_reproducible_and_runs_are_independent() -> None:
    u = drive(5000)
    a = PlantSimulator(PlantConfig(seed=7)).process(u)
    b = PlantSimulator(PlantConfig(seed=7)).process(u)
    assert np.array_equal(a, b)
    soft = simulate_run(PlantConfig(), "soft", u, preroll_s=0.05)
    hard = simulate_run(PlantConfig(), "hard", u, preroll_s=0.05)
    n_soft = soft.photodiode_V - soft.deflection_m / 85e-9
    n_hard = hard.photodiode_V - hard.deflection_m / 85e-9
    assert abs(np.corrcoef(n_soft, n_hard)[0, 1]) < 0.1
    again = simulate_run(PlantConfig(), "soft", u, preroll_s=0.05)
    assert np.array_equal(again.photodiode_V, soft.photodiode_V)


def test_select_surface_resets_state() -> None:
    u = drive(5000)
    plant = PlantSimulator(PlantConfig(noise_V_rms=0.0), "soft")
    first = plant.process(u, return_internals=True)
    plant.select_surface("hard")
    assert plant.surface == "hard" and plant.sample_index == 0
    plant.select_surface("soft")
    second = plant.process(u, return_internals=True)
    assert np.array_equal(first.force_N, second.force_N)
    with pytest.raises(ValueError, match="surface"):
        plant.select_surface("glass")


def test_soft_deflects_less_than_hard_and_indentation_matches_eq7() -> None:
    u = drive(50_000)
    cfg = PlantConfig(noise_V_rms=0.0)
    soft = simulate_run(cfg, "soft", u)
    hard = simulate_run(cfg, "hard", u)
    # same drive history on both surfaces -> identical piezo motion (hysteresis cancels)
    assert np.array_equal(soft.z_piezo_m, hard.z_piezo_m)
    # Eq. 7 with noise-free signals: Z_I = C_t (d_H - d_S) / C_t is the indentation
    np.testing.assert_allclose(
        hard.deflection_m - soft.deflection_m, soft.indentation_m, rtol=1e-9, atol=1e-18
    )
    assert np.all(soft.indentation_m > 0)
    assert 2e-9 < soft.force_N.mean() < 4e-9  # the paper's ~3 nN preload regime


def test_cyclic_preroll_gives_periodic_steady_state() -> None:
    w = drive(25_000, 4)  # 0.5 s period
    run = simulate_run(PlantConfig(noise_V_rms=0.0), "soft", np.tile(w, 2), preroll_s=0.5)
    first, second = run.force_N[:25_000], run.force_N[25_000:]
    assert np.max(np.abs(second - first)) < 1e-6 * np.max(np.abs(first))
    assert run.drive_V.size == 50_000 and np.array_equal(run.drive_V, np.tile(w, 2))


def test_frequency_response_delegates_to_z_dynamics() -> None:
    plant = PlantSimulator()
    assert plant.frequency_response(np.array([0.0]))[0] == pytest.approx(10e-9)
    assert plant.dc_gain_m_per_V == pytest.approx(10e-9)


def test_process_rejects_bad_input() -> None:
    plant = PlantSimulator()
    with pytest.raises(ValueError, match="non-finite"):
        plant.process(np.array([1.0, np.inf]))
    with pytest.raises(ValueError, match="1-D"):
        plant.process(np.zeros((2, 3)))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(oversampling=0), "oversampling"),
        (dict(oversampling=2.5), "oversampling"),
        (dict(oversampling=True), "oversampling"),
        (dict(sample_rate_Hz=-1.0), "sample_rate_Hz"),
        (dict(sample_rate_Hz=float("nan")), "sample_rate_Hz"),
        (dict(noise_V_rms=-1e-3), "noise_V_rms"),
        (dict(surface_position_m=float("inf")), "surface_position_m"),
        (dict(seed=-1), "seed"),
        (dict(prony=PronySeries(-1e-6, (), ())), "J0"),
        (dict(prony=PronySeries(1e-6, (-2e-6,), (1e-3,))), r"J\(0\)"),
        (dict(tip="sharp"), "tip"),
    ],
)
def test_bad_config(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PlantConfig(**kwargs)


def test_bad_surface_name() -> None:
    with pytest.raises(ValueError, match="surface must be one of"):
        PlantSimulator(PlantConfig(), "sapphire")  # type: ignore[arg-type]
