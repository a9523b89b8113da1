"""Prony model identities (Eq. 10-12) and the Prony fits against Table II ground truth."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from nbvs_ros.core.identification.compliance import (
    compliance_spectrum,
    force_from_deflection,
    indentation_from_deflections,
    three_halves_power,
)
from nbvs_ros.core.identification.prony_fit import fit_prony
from nbvs_ros.core.model.rig import TABLE_II_AVERAGE, Calibration, Tip
from tests.core.test_compliance import FS, make_deflections, make_record

T2 = TABLE_II_AVERAGE
TRUTH = np.r_[T2.J0_per_Pa, T2.J_per_Pa, T2.tau_s]
NAMES = ["J0", "J1", "J2", "J3", "J4", "tau1", "tau2", "tau3", "tau4"]


def params(s) -> np.ndarray:
    return np.r_[s.J0_per_Pa, s.J_per_Pa, s.tau_s]


def stderrs(s) -> np.ndarray:
    return np.r_[s.J0_stderr, s.J_stderr, s.tau_stderr]


def noisy_spectrum(p, h, seed):
    cal, tip = Calibration(), Tip()
    ds, dh = make_deflections(p, h, cal, seed=seed)
    F, Z = force_from_deflection(ds, cal), indentation_from_deflections(ds, dh, cal)
    return compliance_spectrum(F, three_halves_power(Z)[0], FS, tip.C1_per_sqrt_m)


@pytest.fixture(scope="module")
def record():
    return make_record()


@pytest.fixture(scope="module")
def clean_spectrum(record):
    p, h = record
    return compliance_spectrum(p, three_halves_power(h)[0], FS, Tip().C1_per_sqrt_m)


@pytest.fixture(scope="module")
def noisy(record):
    return noisy_spectrum(*record, seed=7)


# --------------------------------------------------------------------------- identities


def test_limits_and_moduli():
    assert T2.J_instantaneous_per_Pa == pytest.approx(T2.J0_per_Pa + sum(T2.J_per_Pa))
    assert T2.J_relaxed_per_Pa == T2.J0_per_Pa
    assert T2.creep(0.0) == pytest.approx(T2.J_instantaneous_per_Pa, rel=1e-12)
    assert T2.creep(1e3) == pytest.approx(T2.J0_per_Pa, rel=1e-12)
    assert T2.scaled_complex(1e-9) == pytest.approx(T2.J0_per_Pa, rel=1e-9)  # jwJ -> J(inf)
    assert T2.scaled_complex(1e12) == pytest.approx(T2.J_instantaneous_per_Pa, rel=1e-6)
    # the paper's moduli: about 1.33 MPa... (Table II average gives 0.617 MPa and 0.110 MPa)
    assert T2.instantaneous_modulus_Pa == pytest.approx(1 / 1.62e-6, rel=1e-12)
    assert T2.relaxed_modulus_Pa == pytest.approx(1 / 9.11e-6, rel=1e-12)


def test_eq12_times_jw_matches_model():
    w = np.geomspace(1.0, 1e5, 50)
    J, tau = np.array(T2.J_per_Pa), np.array(T2.tau_s)
    wt = w[:, None] * tau
    # Eq. 12: J(jw) = (sum J tau w/(1+tau^2w^2))/w + [J0 + sum J tau^2 w^2/(1+...)](-1/w) j
    eq12 = (
        np.sum(J * wt / (1 + wt**2), 1) / w
        - 1j * (T2.J0_per_Pa + np.sum(J * wt**2 / (1 + wt**2), 1)) / w
    )
    jw_eq12 = 1j * w * eq12
    np.testing.assert_allclose(jw_eq12, T2.scaled_complex(w), rtol=1e-12)
    assert np.all(T2.scaled_complex(w).imag < 0)  # e^{-jwt} convention


def test_eq11_is_fourier_transform_of_eq10():
    # the transient part of Eq. 10 transforms to sum J_i / (jw + 1/tau_i) (Eq. 11, e^{-jwt})
    w = 2 * np.pi * 300.0
    J, tau = np.array(T2.J_per_Pa), np.array(T2.tau_s)

    def g(t):
        return float(T2.creep(t)) - T2.J0_per_Pa

    edges = np.r_[0.0, np.geomspace(1e-6, 2.0, 60)]  # J(t) - J0 < 1e-40 beyond 2 s
    re = sum(
        quad(g, a, b, weight="cos", wvar=w, epsabs=1e-22, epsrel=1e-10, limit=200)[0]
        for a, b in zip(edges[:-1], edges[1:], strict=True)
    )
    im = -sum(
        quad(g, a, b, weight="sin", wvar=w, epsabs=1e-22, epsrel=1e-10, limit=200)[0]
        for a, b in zip(edges[:-1], edges[1:], strict=True)
    )
    assert re + 1j * im == pytest.approx(np.sum(J / (1j * w + 1 / tau)), rel=1e-7)


# --------------------------------------------------------------------------- fits


def test_noise_free_recovers_table_ii(clean_spectrum):
    fit = fit_prony(clean_spectrum, order=4)
    np.testing.assert_allclose(params(fit.series), TRUTH, rtol=1e-3)
    assert fit.method == "joint" and fit.order == 4
    assert list(fit.series.tau_s) == sorted(fit.series.tau_s)
    assert fit.relative_rms < 1e-6


def test_noise_free_point_arrays():
    f = np.geomspace(0.5, 4500, 80)
    y = T2.scaled_complex(2 * np.pi * f)
    fit = fit_prony(freq_Hz=f, value=y, order=4)
    np.testing.assert_allclose(params(fit.series), TRUTH, rtol=1e-6)
    assert fit.extra["weighting"] == "relative"


def test_noisy_joint_within_3_percent(noisy):
    assert noisy.n_spikes == 0
    fit = fit_prony(noisy, order=4)
    err = params(fit.series) / TRUTH - 1
    assert np.all(np.abs(err) < 0.03), dict(zip(NAMES, err, strict=True))
    s = fit.series
    assert s.instantaneous_modulus_Pa == pytest.approx(T2.instantaneous_modulus_Pa, rel=5e-3)
    assert s.relaxed_modulus_Pa == pytest.approx(T2.relaxed_modulus_Pa, rel=5e-3)
    # clean synthetic data: no model-error floor, weighted residual ~ 1
    assert fit.extra["model_error_rel"] < 1e-4
    assert 0.7 < fit.rms_residual < 1.3


def test_stderr_sanity(noisy):
    fit = fit_prony(noisy, order=4)
    err = params(fit.series) - TRUTH
    sd = stderrs(fit.series)
    assert np.all(sd > 0)
    assert np.all(np.abs(err) < 5 * sd), dict(zip(NAMES, err / sd, strict=True))
    assert np.all(sd / np.abs(TRUTH) < 0.02)
    C = fit.covariance
    assert C.shape == (9, 9)
    np.testing.assert_allclose(np.sqrt(np.diag(C)), sd, rtol=1e-9)
    assert fit.instantaneous_modulus_stderr_Pa > 0 and fit.relaxed_modulus_stderr_Pa > 0


def test_stderr_matches_monte_carlo_scatter(record):
    p, h = record
    errs, sds = [], []
    for seed in range(12):
        fit = fit_prony(noisy_spectrum(p, h, seed=100 + seed), order=4)
        errs.append(params(fit.series) / TRUTH - 1)
        sds.append(stderrs(fit.series) / np.abs(TRUTH))
    ratio = np.std(errs, axis=0, ddof=1) / np.mean(sds, axis=0)
    # 12 runs: the scatter estimate is good to ~ +-40 %
    assert np.all((ratio > 0.5) & (ratio < 1.7)), dict(zip(NAMES, ratio, strict=True))


def test_order_selection_picks_four(noisy):
    fit = fit_prony(noisy)
    assert fit.order == 4
    assert set(fit.criterion_values) == set(range(1, 7))
    assert fit.criterion == "bic"
    assert min(fit.criterion_values, key=fit.criterion_values.get) == 4


def test_paper_method_three_columns(noisy):
    fit = fit_prony(noisy, order=4, method="paper")
    assert fit.method == "paper"
    assert fit.real is not None and fit.imag is not None and fit.average is fit.series
    assert np.isnan(fit.imag.J0_per_Pa) and fit.imag.J0_stderr is None  # "NA" in Table II
    assert fit.average.J0_per_Pa == fit.real.J0_per_Pa
    np.testing.assert_allclose(
        fit.average.J_per_Pa, 0.5 * (np.array(fit.real.J_per_Pa) + fit.imag.J_per_Pa)
    )
    np.testing.assert_allclose(fit.average.tau_s, 0.5 * (np.array(fit.real.tau_s) + fit.imag.tau_s))
    for s in (fit.real, fit.average):
        err = params(s) / TRUTH - 1
        assert np.all(np.abs(err) < 0.03), dict(zip(NAMES, err, strict=True))
    err_im = np.r_[fit.imag.J_per_Pa, fit.imag.tau_s] / TRUTH[1:] - 1
    assert np.all(np.abs(err_im) < 0.05)


def test_bad_arguments():
    f = np.geomspace(1, 1000, 30)
    y = T2.scaled_complex(2 * np.pi * f)
    with pytest.raises(ValueError, match="method"):
        fit_prony(freq_Hz=f, value=y, method="nlinfit")
    with pytest.raises(ValueError, match="weighting"):
        fit_prony(freq_Hz=f, value=y, weighting="magic")
    with pytest.raises(ValueError, match="needs more than"):
        fit_prony(freq_Hz=f[:4], value=y[:4], order=4)
