"""Beam-theory constants against literature values and the beam ODE; the thermal simulation
against the SHO closed forms (variance, autocorrelation, PSD); the van der Waals snap-in."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from nbvs_ros.core.physics.cantilever import (
    BOLTZMANN_J_PER_K,
    Cantilever,
    modal_energy_fraction,
    mode_eigenvalue,
    mode_shape,
    optical_lever_chi,
    optical_lever_factor,
    snap_in_gap_m,
    thermal_deflection_record,
    thermal_photodiode_record,
    van_der_waals_deflection_m,
)

KT = BOLTZMANN_J_PER_K * 298.15
ALPHA_1 = 1.87510407  # clamped-free beam, first root of 1 + cos a cosh a = 0 (tables)


def test_literature_constants() -> None:
    # Butt & Jaschke 1995; Hutter 2005; clamped-free beam tables (e.g. Timoshenko)
    assert mode_eigenvalue(1) == pytest.approx(1.8751, abs=1e-4)
    assert mode_eigenvalue(2) == pytest.approx(4.6941, abs=1e-4)
    assert mode_eigenvalue(3) == pytest.approx(7.8548, abs=1e-4)
    assert modal_energy_fraction(1) == pytest.approx(0.971, abs=1e-3)
    assert optical_lever_chi(1) == pytest.approx(1.09, abs=5e-3)
    assert optical_lever_factor(1) == pytest.approx(0.8174, abs=1e-3)


def test_modal_fractions_add_up_to_the_static_compliance() -> None:
    # sum_n 12 / alpha_n^4 = 1; the tail beyond mode 30 uses alpha_n ~ (n - 1/2) pi
    head = sum(modal_energy_fraction(n) for n in range(1, 31))
    tail = sum(12.0 / ((n - 0.5) * math.pi) ** 4 for n in range(31, 20000))
    assert head + tail == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("mode", [1, 2, 3, 8])
def test_mode_shape_meets_the_clamped_free_boundary_conditions(mode: int) -> None:
    h = 1e-3

    def phi(x: float) -> float:
        return float(mode_shape(x, mode))

    scale = abs(phi(1.0))
    assert scale == pytest.approx(2.0, rel=1e-9)
    assert abs(phi(0.0)) < 1e-12
    a = mode_eigenvalue(mode)
    # clamp: phi(0) = phi'(0) = 0, so phi(x) = a^2 x^2 (1 + O(a x)) (phi''(0) = 2 a^2)
    x = 1e-4
    assert phi(x) == pytest.approx(a * a * x * x, rel=2 * a * x)
    d2 = (phi(1 + h) - 2 * phi(1) + phi(1 - h)) / h**2  # bending moment at the free end
    d3 = (phi(1 + 2 * h) - 2 * phi(1 + h) + 2 * phi(1 - h) - phi(1 - 2 * h)) / (2 * h**3)
    assert abs(d2) < 1e-4 * a**2 * scale
    assert abs(d3) < 1e-3 * a**3 * scale
    # chi from a finite-difference end slope, independent of the analytic derivative
    slope = (phi(1 + h) - phi(1 - h)) / (2 * h)
    assert optical_lever_chi(mode) == pytest.approx(1.5 * phi(1.0) / slope, rel=1e-5)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("spring_constant_N_per_m", 0.0),
        ("resonance_Hz", -1.0),
        ("quality_factor", math.nan),
        ("temperature_K", math.inf),
    ],
)
def test_cantilever_refuses_bad_fields(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        Cantilever(**{field: value})


def test_mode_must_be_a_positive_integer() -> None:
    for bad in (0, 1.0, True, 10_000):
        with pytest.raises(ValueError, match="mode"):
            mode_eigenvalue(bad)  # type: ignore[arg-type]


def _sho_autocorrelation(tau_s: np.ndarray, lever: Cantilever) -> np.ndarray:
    w0 = 2 * math.pi * lever.resonance_Hz
    q = lever.quality_factor
    root = math.sqrt(1 - 1 / (4 * q * q))
    wd = w0 * root
    var = 12 / ALPHA_1**4 * KT / lever.spring_constant_N_per_m  # tabulated alpha_1
    return np.asarray(
        var
        * np.exp(-w0 * tau_s / (2 * q))
        * (np.cos(wd * tau_s) + np.sin(wd * tau_s) / (2 * q * root))
    )


def test_record_variance_and_autocorrelation_match_the_sho() -> None:
    lever = Cantilever(0.08, 30e3, 20.0, 298.15)
    fs, n = 250e3, 1_000_000
    z = thermal_deflection_record(lever, fs, n, np.random.default_rng(1))
    assert z.shape == (n,)
    lags = np.arange(0, 4000)
    r = _sho_autocorrelation(lags / fs, lever)
    var0 = r[0]
    assert var0 == pytest.approx(0.9707 * KT / 0.08, rel=1e-4)
    # standard error of the sample variance of a Gaussian process: sqrt(2 sum_k R_k^2 / n)
    se = math.sqrt(2 * (r[0] ** 2 + 2 * np.sum(r[1:] ** 2)) / n)
    assert abs(np.mean(z * z) - var0) < 4 * se
    # normalised autocorrelation at lags up to ~2 correlation times (53 samples each)
    k = np.arange(0, 120, 3)
    acf = np.array([np.mean(z[: n - j] * z[j:]) for j in k]) / np.mean(z * z)
    rho = r[k] / var0
    bartlett = math.sqrt((1 + 2 * np.sum((r[1:] / var0) ** 2)) / n)
    assert np.max(np.abs(acf - rho)) < 6 * bartlett


def test_record_psd_matches_the_continuous_sho_near_the_peak() -> None:
    lever = Cantilever(0.05, 20e3, 30.0, 300.0)
    fs = 200e3
    z = thermal_deflection_record(lever, fs, 2**20, np.random.default_rng(2))
    f, p = signal.welch(z, fs=fs, nperseg=2**13)
    x = f / 20e3
    var = modal_energy_fraction(1) * BOLTZMANN_J_PER_K * 300.0 / 0.05
    s = (2 * var / (math.pi * 20e3 * 30.0)) / ((1 - x * x) ** 2 + (x / 30.0) ** 2)
    band = np.abs(f - 20e3) < 2 * 20e3 / 30.0  # +-2 linewidths, aliasing < 1e-6 there
    ratio = p[band] / s[band]
    # each bin ~ chi^2 with ~2 * 255 / 1.06 degrees of freedom; mean of ~50 bins
    assert np.mean(ratio) == pytest.approx(1.0, abs=0.03)
    assert np.std(ratio) < 0.12


def test_exact_discretisation_holds_at_a_coarse_sample_rate() -> None:
    # fs below the resonance (and an overdamped lever): an Euler scheme would be far off
    for q in (20.0, 0.3):
        lever = Cantilever(0.1, 30e3, q, 298.15)
        z = thermal_deflection_record(lever, 7e3, 400_000, np.random.default_rng(3))
        truth = modal_energy_fraction(1) * KT / 0.1
        assert np.var(z) == pytest.approx(truth, rel=0.02)


def test_photodiode_record_carries_the_butt_jaschke_factor() -> None:
    lever = Cantilever(0.08, 30e3, 20.0, 298.15)
    c = 70e-9
    v = thermal_photodiode_record(lever, c, 250e3, 1_000_000, np.random.default_rng(4))
    assert np.mean(v * v) == pytest.approx(0.8174 * KT / (0.08 * c * c), rel=0.02)
    with pytest.raises(ValueError, match="sensitivity_m_per_V"):
        thermal_photodiode_record(lever, 0.0, 250e3, 10, np.random.default_rng(0))
    with pytest.raises(ValueError, match="n_samples"):
        thermal_deflection_record(lever, 250e3, 0, np.random.default_rng(0))


def test_van_der_waals_snap_in_closed_forms() -> None:
    h, r, k = 1e-19, 20e-9, 0.08
    gap_star = snap_in_gap_m(h, r, k)
    assert gap_star == pytest.approx((9 * h * r / (8 * k)) ** (1 / 3), rel=1e-12)
    # at the instability the force gradient H R / (3 D^3) equals K, with D = 2/3 gap*
    d_star = 2 * gap_star / 3
    assert h * r / (3 * d_star**3) == pytest.approx(k, rel=1e-9)
    for gap in (1.01 * gap_star, 2 * gap_star, 50e-9):
        d = van_der_waals_deflection_m(gap, h, r, k)
        assert d is not None and -gap / 3 < d < 0
        assert k * d == pytest.approx(-h * r / (6 * (gap + d) ** 2), rel=1e-9)
    far = van_der_waals_deflection_m(1e-6, h, r, k)
    assert far == pytest.approx(-h * r / (6 * k * 1e-12), rel=1e-3)
    assert van_der_waals_deflection_m(0.99 * gap_star, h, r, k) is None
    assert van_der_waals_deflection_m(1e-9, 0.0, r, k) == 0.0
    assert snap_in_gap_m(0.0, r, k) == 0.0
    with pytest.raises(ValueError, match="gap_m"):
        van_der_waals_deflection_m(0.0, h, r, k)
    with pytest.raises(ValueError, match="hamaker"):
        snap_in_gap_m(-1e-20, r, k)
