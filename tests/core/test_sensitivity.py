"""InvOLS from synthetic rigid-contact ramps (closed form + Gaussian noise): value within its
stderr, stderr vs Monte-Carlo scatter, contact point, and every refusal."""

from __future__ import annotations

import numpy as np
import pytest

from nbvs_ros.core.calibration.sensitivity import InvolsFit, SensitivityFitError, fit_force_curve

C_T = 70e-9  # m/V
Z_C = 12e-9  # contact point (m)
FREE_V = 0.15
SIGMA_V = 2e-3


def _ramp(rng: np.random.Generator, n: int = 400, sigma: float = SIGMA_V) -> tuple:
    z = np.linspace(-150e-9, 150e-9, n)
    v = FREE_V + np.clip(z - Z_C, 0.0, None) / C_T + sigma * rng.standard_normal(n)
    return z, v


def test_invols_and_contact_point_of_a_rigid_ramp() -> None:
    z, v = _ramp(np.random.default_rng(1))
    fit = fit_force_curve(z, v)
    assert isinstance(fit, InvolsFit)
    assert abs(fit.sensitivity_m_per_V - C_T) < 3 * fit.sensitivity_stderr_m_per_V
    assert fit.sensitivity_stderr_m_per_V / C_T < 0.01
    assert abs(fit.slope_V_per_m - 1 / C_T) < 3 * fit.slope_stderr_V_per_m
    assert fit.contact_z_m == pytest.approx(Z_C, abs=1e-9)
    assert fit.free_level_V == pytest.approx(FREE_V, abs=3 * SIGMA_V / np.sqrt(150))
    assert fit.residual_rms_V == pytest.approx(SIGMA_V, rel=0.2)
    assert fit.r_squared > 0.99
    # fitted points: rise between 20 % and 90 % of the maximal rise (138 nm of contact)
    zf = z[fit.fitted]
    assert fit.n_points == zf.size >= 4
    assert zf.min() >= Z_C + 0.2 * (150e-9 - Z_C) - 1e-9
    assert zf.max() <= Z_C + 0.9 * (150e-9 - Z_C) + 1e-9


def test_stderr_matches_the_monte_carlo_scatter() -> None:
    rng = np.random.default_rng(2)
    c, s = [], []
    for _ in range(300):
        fit = fit_force_curve(*_ramp(rng, n=120, sigma=5e-3))
        c.append(fit.sensitivity_m_per_V)
        s.append(fit.sensitivity_stderr_m_per_V)
    scatter = float(np.std(c, ddof=1))
    assert scatter / float(np.mean(s)) == pytest.approx(1.0, abs=0.15)
    assert abs(float(np.mean(c)) - C_T) < 4 * scatter / np.sqrt(300)


def test_weighted_fit_with_sem() -> None:
    rng = np.random.default_rng(3)
    c, s = [], []
    for _ in range(200):
        z = np.linspace(-150e-9, 150e-9, 150)
        sem = np.where(z > 60e-9, 8e-3, 2e-3)  # noisier far into contact
        v = FREE_V + np.clip(z - Z_C, 0.0, None) / C_T + sem * rng.standard_normal(z.size)
        fit = fit_force_curve(z, v, sem_V=sem)
        c.append(fit.sensitivity_m_per_V)
        s.append(fit.sensitivity_stderr_m_per_V)
    # the stderr from sem is (nearly) fixed; it must match the scatter
    assert np.std(c, ddof=1) / np.mean(s) == pytest.approx(1.0, abs=0.15)
    assert abs(np.mean(c) - C_T) < 4 * np.std(c, ddof=1) / np.sqrt(200)


def test_noiseless_ramp_is_exact() -> None:
    z = np.linspace(-100e-9, 100e-9, 201)
    v = 0.02 + np.clip(z - 5e-9, 0.0, None) / 45e-9
    fit = fit_force_curve(z, v, fit_range=(0.1, 0.95))
    assert fit.sensitivity_m_per_V == pytest.approx(45e-9, rel=1e-9)
    assert fit.contact_z_m == pytest.approx(5e-9, abs=1e-15)
    assert fit.free_level_V == pytest.approx(0.02, abs=1e-12)


def test_refusals() -> None:
    rng = np.random.default_rng(4)
    z, v = _ramp(rng)
    with pytest.raises(SensitivityFitError, match="same length"):
        fit_force_curve(z, v[:-1])
    bad = v.copy()
    bad[7] = np.nan
    with pytest.raises(SensitivityFitError, match="NaN"):
        fit_force_curve(z, bad)
    with pytest.raises(SensitivityFitError, match="strictly increasing"):
        fit_force_curve(z[::-1], v[::-1])
    with pytest.raises(SensitivityFitError, match="strictly increasing"):
        fit_force_curve(rng.permutation(z), v)
    with pytest.raises(SensitivityFitError, match="no contact"):
        fit_force_curve(z, FREE_V + SIGMA_V * rng.standard_normal(z.size))
    with pytest.raises(SensitivityFitError, match="invert"):
        fit_force_curve(z, 2 * FREE_V - v)
    with pytest.raises(SensitivityFitError, match="fit_range"):
        fit_force_curve(z, v, fit_range=(0.9, 0.2))
    with pytest.raises(SensitivityFitError, match="sem_V"):
        fit_force_curve(z, v, sem_V=np.zeros(z.size))
    # contact only in the last 4 points: too few inside the 20..90 % window
    zs = np.linspace(-100e-9, 0.0, 60)
    vs = FREE_V + np.clip(zs - zs[-4], 0.0, None) / C_T + 1e-4 * rng.standard_normal(60)
    with pytest.raises(SensitivityFitError, match="points in the fit window"):
        fit_force_curve(zs, vs)
    # the ramp starts in contact: no free level
    zc = np.linspace(20e-9, 150e-9, 100)
    vc = FREE_V + (zc - Z_C) / C_T + SIGMA_V * rng.standard_normal(100)
    with pytest.raises(SensitivityFitError, match="free points"):
        fit_force_curve(zc, vc)
    assert issubclass(SensitivityFitError, ValueError)
