"""Thermal tune against the simulated lever (the truth is the Cantilever that was simulated):
K within its stderr, Monte-Carlo scatter vs the reported stderr, Welch statistics of white
noise, an exact model PSD, and the refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from nbvs_ros.core.calibration.thermal import (
    ThermalFit,
    ThermalFitError,
    fit_sho,
    sho_psd,
    spring_constant,
    thermal_psd,
    welch_statistics,
)
from nbvs_ros.core.physics.cantilever import (
    BOLTZMANN_J_PER_K,
    Cantilever,
    thermal_photodiode_record,
)

LEVER = Cantilever(spring_constant_N_per_m=0.08, resonance_Hz=30e3, quality_factor=20.0)
C_T = 70e-9  # static InvOLS (m/V)
NOISE_V_PER_RTHZ = 3.16e-6  # one-sided white photodiode noise density
FS = 250e3
N = 500_000  # 2 s
BUTT_JASCHKE = 0.8174  # K = 0.8174 k_B T / <z*^2> (Butt & Jaschke 1995)


def _record(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    v = thermal_photodiode_record(LEVER, C_T, FS, N, rng)
    return v + NOISE_V_PER_RTHZ * math.sqrt(FS / 2) * rng.standard_normal(N)


def test_spring_constant_of_a_simulated_lever() -> None:
    f, p, n_avg = thermal_psd(_record(11), FS)
    fit = fit_sho(f, p, n_avg)
    k = spring_constant(fit, C_T)
    assert abs(k.spring_constant_N_per_m - 0.08) < 3 * k.stderr_N_per_m
    assert k.spring_constant_N_per_m == pytest.approx(0.08, rel=0.05)
    assert k.optical_lever_factor == pytest.approx(BUTT_JASCHKE, abs=1e-3)
    assert abs(fit.resonance_Hz - 30e3) < 4 * fit.resonance_stderr_Hz
    assert abs(fit.quality_factor - 20.0) < 4 * fit.quality_factor_stderr
    assert fit.floor_V2_per_Hz == pytest.approx(NOISE_V_PER_RTHZ**2, rel=0.05)
    assert 0.8 < fit.reduced_chi2 < 1.2
    assert fit.band_Hz[0] < 30e3 < fit.band_Hz[1]
    # resolution fine against the 1.5 kHz linewidth
    assert f[1] - f[0] < 1.5e3 / 15


def test_monte_carlo_scatter_matches_the_reported_stderr() -> None:
    ks, ses = [], []
    for seed in range(20):
        f, p, n_avg = thermal_psd(_record(100 + seed), FS)
        k = spring_constant(fit_sho(f, p, n_avg), C_T)
        ks.append(k.spring_constant_N_per_m)
        ses.append(k.stderr_N_per_m)
    scatter = float(np.std(ks, ddof=1))
    assert scatter / float(np.mean(ses)) == pytest.approx(1.0, abs=0.3)
    assert abs(float(np.mean(ks)) - 0.08) < 3 * scatter / math.sqrt(len(ks))


def test_stderr_budget_adds_in_quadrature() -> None:
    f, p, n_avg = thermal_psd(_record(12), FS)
    fit = fit_sho(f, p, n_avg)
    k = spring_constant(fit, C_T, 0.7e-9, 300.0, 1.5)
    r_fit = fit.mean_square_stderr_V2 / fit.mean_square_V2
    expected = math.sqrt(r_fit**2 + 0.02**2 + 0.005**2)
    assert k.stderr_N_per_m / k.spring_constant_N_per_m == pytest.approx(expected, rel=1e-9)
    assert k.relative_stderr_sensitivity == pytest.approx(0.02)
    assert k.relative_stderr_temperature == pytest.approx(0.005)
    truth = BUTT_JASCHKE * BOLTZMANN_J_PER_K * 300.0 / (C_T**2 * fit.mean_square_V2)
    assert k.spring_constant_N_per_m == pytest.approx(truth, rel=1e-3)
    assert spring_constant(fit, C_T, factor=1.0).spring_constant_N_per_m == pytest.approx(
        BOLTZMANN_J_PER_K * 298.15 / (C_T**2 * fit.mean_square_V2)
    )
    with pytest.raises(ThermalFitError, match="sensitivity_m_per_V"):
        spring_constant(fit, 0.0)
    with pytest.raises(ThermalFitError, match="temperature_stderr_K"):
        spring_constant(fit, C_T, temperature_stderr_K=-1.0)


def test_fit_recovers_an_exact_model_psd() -> None:
    f = np.arange(1, 4097) * 25.0
    p = sho_psd(f, 2e-12, 21e3, 35.0, 3e-13)
    fit = fit_sho(f, p, 100.0, band_Hz=(7e3, 63e3))
    assert fit.resonance_Hz == pytest.approx(21e3, rel=1e-9)
    assert fit.quality_factor == pytest.approx(35.0, rel=1e-8)
    assert fit.amplitude_V2_per_Hz == pytest.approx(2e-12, rel=1e-8)
    assert fit.floor_V2_per_Hz == pytest.approx(3e-13, rel=1e-6)
    # area of the SHO term by direct quadrature of the model over 0..inf
    x = np.linspace(0, 200, 2_000_001)
    area = 21e3 * np.trapezoid(2e-12 / ((1 - x * x) ** 2 + (x / 35.0) ** 2), x)
    assert fit.mean_square_V2 == pytest.approx(area, rel=1e-4)
    assert fit.reduced_chi2 < 1e-12


def test_welch_statistics_of_white_noise() -> None:
    # per-bin relative variance 1 / n_eff, and the variance of a band average inflated by
    # the bin-correlation factor, both measured on white noise
    m, n = 512, 2**15
    n_eff, corr = welch_statistics(m, n)
    rng = np.random.default_rng(5)
    bins = []
    means = []
    for _ in range(300):
        _, p = signal.welch(rng.standard_normal(n), nperseg=m)
        bins.append(p[10:240])
        means.append(np.mean(p[10:240]))
    b = np.asarray(bins)
    rel_var = float(np.var(b / np.mean(b)))
    assert rel_var == pytest.approx(1 / n_eff, rel=0.05)
    band_var = float(np.var(np.asarray(means) / np.mean(b)))
    assert band_var == pytest.approx(corr / (n_eff * 230), rel=0.25)


def test_psd_parseval_and_segment_choice() -> None:
    x = _record(13)
    f, p, n_avg = thermal_psd(x, FS, segment_samples=2**12)
    assert f[0] > 0 and f[1] - f[0] == pytest.approx(FS / 2**12)
    assert np.sum(p) * (f[1] - f[0]) == pytest.approx(np.var(x), rel=0.01)
    assert n_avg == pytest.approx((N // 2**11 - 1) / (1 + 2 / 36), rel=0.01)
    with pytest.raises(ThermalFitError, match="segment_samples"):
        thermal_psd(x, FS, segment_samples=N + 1)


def test_white_noise_only_is_refused() -> None:
    rng = np.random.default_rng(6)
    x = NOISE_V_PER_RTHZ * math.sqrt(FS / 2) * rng.standard_normal(N)
    f, p, n_avg = thermal_psd(x, FS)
    with pytest.raises(ThermalFitError, match="no resonance peak"):
        fit_sho(f, p, n_avg)


def test_peak_at_the_band_edge_is_refused() -> None:
    f, p, n_avg = thermal_psd(_record(14), FS)
    with pytest.raises(ThermalFitError, match="edge"):
        fit_sho(f, p, n_avg, band_Hz=(31e3, 90e3))


@pytest.mark.parametrize(
    "record",
    [np.zeros((10, 10)), np.full(10_000, np.nan), np.zeros(100)],
)
def test_bad_records_are_refused(record: np.ndarray) -> None:
    with pytest.raises(ThermalFitError):
        thermal_psd(record, FS)


def test_fit_refuses_bad_input() -> None:
    f = np.arange(1, 101) * 10.0
    with pytest.raises(ThermalFitError, match="same length"):
        fit_sho(f, np.ones(99), 10.0)
    with pytest.raises(ThermalFitError, match="n_averages"):
        fit_sho(f, np.ones(100), 0.0)
    assert issubclass(ThermalFitError, ValueError)
    assert ThermalFit.__dataclass_params__.frozen  # type: ignore[attr-defined]
