"""Calibration uncertainty budget (core/identification/uncertainty.py) against independent truths.

Truths: Monte-Carlo through the real pipeline (K_t, C_t, R, nu drawn from their
distributions, force and indentation rebuilt from fixed photodiode records by
``analyze_deflections`` and refitted), closed forms of C for the indenters, and the exact
synthetic Lee-Radok records (for the DC identity).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from nbvs_ros.core.identification.analysis import (
    CalibrationInputs,
    FitOptions,
    StaticOptions,
    analyze_deflections,
)
from nbvs_ros.core.identification.budget import compliance_scale
from nbvs_ros.core.identification.compliance import compliance_spectrum, three_halves_power
from nbvs_ros.core.identification.dc_identity import dc_compliance
from nbvs_ros.core.identification.uncertainty import (
    CalibrationUncertainty,
    cone_sources,
    flat_punch_sources,
    paraboloid_sources,
)
from nbvs_ros.core.model.rig import TABLE_II_AVERAGE, Calibration, Tip
from tests.core.test_compliance import FS, make_deflections, make_record

T2 = TABLE_II_AVERAGE
CAL = Calibration()
#: nu below 0.5 so that normal draws stay physical
TIP = Tip(radius_m=57e-9, poisson_ratio=0.3)
SHORT_S = 0.5
ORDER = 3


def params(s) -> np.ndarray:
    return np.r_[s.J0_per_Pa, s.J_per_Pa, s.tau_s]


def moduli(r) -> np.ndarray:
    return np.r_[r.instantaneous_modulus_Pa, r.relaxed_modulus_Pa]


@pytest.fixture(scope="module")
def short_defl():
    p, h = make_record(duration_s=SHORT_S, tip=TIP)
    return make_deflections(p, h, seed=5)


def _fit(ds, dh, cal=CAL, tip=TIP, uncertainty=None):
    inputs = CalibrationInputs(cal, uncertainty)
    return analyze_deflections(ds, dh, FS, inputs, tip, fit=FitOptions(order=ORDER, paper=False))


@pytest.mark.slow
def test_monte_carlo_through_pipeline_matches_propagation(short_defl):
    """Scatter of every parameter and both moduli over calibration draws = the budget (20 %)."""
    ds, dh = short_defl
    sig = dict(K=0.10 * CAL.spring_constant_N_per_m, C=0.05 * CAL.sensitivity_m_per_V)
    sig.update(R=0.10 * TIP.radius_m, nu=0.05)
    unc = CalibrationUncertainty(sig["K"], sig["C"], sig["R"], sig["nu"])
    base = _fit(ds, dh, uncertainty=unc)
    b = base.budget
    assert b is not None and b.unknown == ()
    rng = np.random.default_rng(11)
    draws_p, draws_m = [], []
    for _ in range(60):
        cal = Calibration(
            CAL.spring_constant_N_per_m + sig["K"] * rng.normal(),
            CAL.sensitivity_m_per_V + sig["C"] * rng.normal(),
        )
        tip = Tip(
            TIP.radius_m + sig["R"] * rng.normal(), TIP.poisson_ratio + sig["nu"] * rng.normal()
        )
        r = _fit(ds, dh, cal, tip)
        draws_p.append(params(r.series))
        draws_m.append(moduli(r))
    mc_p = np.std(draws_p, axis=0, ddof=1)
    mc_m = np.std(draws_m, axis=0, ddof=1)
    n = ORDER
    ratio_J = mc_p[: n + 1] / b.calibration_stderr[: n + 1]
    ratio_E = (
        mc_m
        / np.r_[
            b.instantaneous_modulus_calibration_stderr_Pa, b.relaxed_modulus_calibration_stderr_Pa
        ]
    )
    print("MC / propagated, J0..Jn:", np.round(ratio_J, 3), "E(0), E(inf):", np.round(ratio_E, 3))
    assert np.all(np.abs(ratio_J - 1) < 0.2), ratio_J
    assert np.all(np.abs(ratio_E - 1) < 0.2), ratio_E
    # taus: no calibration error (propagated 0); the MC scatter is fit-tolerance noise only
    assert np.all(b.calibration_stderr[n + 1 :] == 0)
    assert np.all(mc_p[n + 1 :] < 1e-4 * b.statistical_stderr[n + 1 :]), mc_p[n + 1 :]


@pytest.mark.parametrize(
    "static", ["given", pytest.param("self_consistent", marks=pytest.mark.slow)]
)
def test_rerun_with_perturbed_inputs_scales_every_J_and_keeps_taus(static):
    """The scaling claim itself, checked by rerunning the analysis (not trusted)."""
    p, h = make_record(duration_s=2.0)
    ds, dh = make_deflections(p, h, seed=3)
    if static == "self_consistent":  # hard-run contact point unknown
        dh = dh - 0.7 * h.min() / CAL.sensitivity_m_per_V
    tip = Tip()

    def run(cal=CAL, t=tip):
        r = analyze_deflections(
            ds,
            dh,
            FS,
            CalibrationInputs(cal),
            t,
            fit=FitOptions(order=4, paper=False),
            static=StaticOptions(static),
        )
        assert r.static is None or r.static.converged
        return r

    r0 = run()
    k, c = CAL.spring_constant_N_per_m, CAL.sensitivity_m_per_V
    cases = (  # (inputs, closed-form C ratio, K ratio, C_t ratio)
        (dict(cal=Calibration(1.1 * k, c)), 1.0, 1.1, 1.0),
        (dict(cal=Calibration(k, 1.1 * c)), 1.0, 1.0, 1.1),
        (dict(t=Tip(1.1 * tip.radius_m, tip.poisson_ratio)), 1 / math.sqrt(1.1), 1.0, 1.0),
        (dict(t=Tip(tip.radius_m, 0.4)), (1 - 0.4**2) / (1 - 0.5**2), 1.0, 1.0),
    )
    n = 4
    for kw, C_ratio, K_ratio, Ct_ratio in cases:
        r = run(**kw)
        truth = Ct_ratio**0.5 / (C_ratio * K_ratio)  # C_t^(m-1) / (C K_t), m = 3/2
        ratio = params(r.series)[: n + 1] / params(r0.series)[: n + 1]
        np.testing.assert_allclose(ratio, truth, rtol=1e-6)
        np.testing.assert_allclose(r.series.tau_s, r0.series.tau_s, rtol=1e-6)
        assert compliance_scale(1.5, K_ratio, Ct_ratio, C_ratio) == pytest.approx(truth)


def test_ten_percent_radius_error_moves_both_moduli_by_4_65_percent(short_defl):
    ds, dh = short_defl
    shift = 1 - 1 / math.sqrt(1.1)  # closed form: E ~ C ~ R^-1/2
    assert shift == pytest.approx(0.0465, abs=5e-5)
    unc = CalibrationUncertainty(size_stderr=0.1 * TIP.radius_m)
    r0 = _fit(ds, dh, uncertainty=unc)
    r1 = _fit(ds, dh, tip=Tip(1.1 * TIP.radius_m, TIP.poisson_ratio))
    np.testing.assert_allclose(1 - moduli(r1) / moduli(r0), shift, rtol=1e-6)
    b = r0.budget
    assert b is not None
    src = {s.name: s for s in b.sources}["tip_radius"]
    assert src.modulus_shift_plus == pytest.approx(-shift, rel=1e-12)
    assert b.relative_calibration_stderr == pytest.approx(0.05, rel=1e-12)  # first order
    assert b.relaxed_modulus_calibration_stderr_Pa == pytest.approx(0.05 * r0.relaxed_modulus_Pa)
    d = r0.to_dict()
    radius = next(s for s in d["uncertainty"]["sources"] if s["name"] == "tip_radius")
    assert radius["modulus_shift_plus_one_sigma"] == pytest.approx(-shift, rel=1e-12)
    assert set(d["uncertainty"]["unknown_sources"]) == {
        "spring_constant",
        "sensitivity",
        "poisson_ratio",
    }


def test_statistical_keys_unchanged_and_total_is_quadrature(short_defl):
    ds, dh = short_defl
    plain = _fit(ds, dh)
    unc = CalibrationUncertainty(0.003, 4e-9, 5e-9, 0.02)
    r = _fit(ds, dh, uncertainty=unc)
    d0, d = plain.to_dict(), r.to_dict()
    for key in ("instantaneous_modulus_stderr_Pa", "relaxed_modulus_stderr_Pa"):
        assert d[key] == d0[key] and d[key] is not None
    for key in ("J0_stderr", "J_stderr", "tau_stderr"):
        assert d["prony"][key] == d0["prony"][key]
    # statistical stderr of 1/J0 is the delta method on the fit covariance
    cov = r.fit.covariance
    assert d["relaxed_modulus_stderr_Pa"] == pytest.approx(
        math.sqrt(cov[0, 0]) / r.series.J0_per_Pa**2, rel=1e-9
    )
    rel = math.sqrt(
        (0.003 / CAL.spring_constant_N_per_m) ** 2
        + (0.5 * 4e-9 / CAL.sensitivity_m_per_V) ** 2
        + (0.5 * 5e-9 / TIP.radius_m) ** 2
        + (2 * 0.3 / (1 - 0.09) * 0.02) ** 2
    )
    for e in ("instantaneous", "relaxed"):
        val, stat = d[f"{e}_modulus_Pa"], d[f"{e}_modulus_stderr_Pa"]
        assert d[f"{e}_modulus_calibration_stderr_Pa"] == pytest.approx(rel * val, rel=1e-9)
        assert d[f"{e}_modulus_total_stderr_Pa"] == pytest.approx(math.hypot(stat, rel * val))
    p = d["prony"]
    assert p["J0_calibration_stderr"] == pytest.approx(rel * r.series.J0_per_Pa, rel=1e-9)
    np.testing.assert_allclose(p["J_calibration_stderr"], rel * np.abs(r.series.J_per_Pa))
    assert p["tau_calibration_stderr"] == [0.0] * ORDER
    np.testing.assert_allclose(
        p["J_total_stderr"], np.hypot(p["J_stderr"], p["J_calibration_stderr"])
    )


def _numeric_dlnC(C, x, h=1e-6):
    return (math.log(C(x * (1 + h))) - math.log(C(x * (1 - h)))) / (2 * h * x)


def test_generic_indenters_against_closed_forms():
    """Cone (m = 2) and flat punch (m = 1) plug in: d ln s/dp from the closed forms of C."""
    nu, alpha, a = 0.3, math.radians(35), 200e-9
    unc = CalibrationUncertainty(0.0065, 8.5e-9, 0.01, 0.02)
    cone = {s.name: s for s in cone_sources(alpha, nu, unc, CAL)}
    C_cone = lambda x: math.pi * (1 - nu**2) / (2 * math.tan(x))  # noqa: E731
    assert cone["half_angle"].dlns_dp == pytest.approx(-_numeric_dlnC(C_cone, alpha), rel=1e-6)
    assert cone["sensitivity"].dlns_dp == pytest.approx(1.0 / CAL.sensitivity_m_per_V)  # m-1=1
    punch = {s.name: s for s in flat_punch_sources(a, nu, unc, CAL)}
    assert punch["sensitivity"].rel_stderr == 0.0  # h^1 / P: C_t cancels
    assert punch["punch_radius"].dlns_dp == pytest.approx(1.0 / a)
    C_nu = lambda v: 1 - v**2  # noqa: E731
    assert punch["poisson_ratio"].dlns_dp == pytest.approx(-_numeric_dlnC(C_nu, nu), rel=1e-6)
    assert punch["spring_constant"].lns_plus == pytest.approx(-math.log(1.1))
    para = {s.name: s for s in paraboloid_sources(TIP, unc, None)}
    assert not para["spring_constant"].known and not para["sensitivity"].known


@pytest.mark.parametrize("bad", [-1e-9, float("nan"), float("inf")])
def test_bad_stderr_refused(bad):
    with pytest.raises(ValueError, match="finite and >= 0"):
        CalibrationUncertainty(spring_constant_stderr_N_per_m=bad)


def test_recorded_zero_means_unknown():
    u = CalibrationUncertainty.from_recorded({"size_stderr": 0.0, "poisson_ratio_stderr": 0.01})
    assert u.size_stderr is None and u.poisson_ratio_stderr == 0.01 and u.any_known


def test_dc_identity_J0_and_its_noise_stderr():
    """J0 from mean(h^3/2) = C1 J0 mean(P): exact on the noise-free record, MC stderr (25 %)."""
    p, h = make_record(duration_s=1.0)
    sp = compliance_spectrum(p, three_halves_power(h)[0], FS, Tip().C1_per_sqrt_m)
    assert dc_compliance(sp).J0_per_Pa == pytest.approx(T2.J0_per_Pa, rel=1e-9)
    vals, ses = [], []
    k, c = CAL.spring_constant_N_per_m, CAL.sensitivity_m_per_V
    for seed in range(100):
        ds, dh = make_deflections(p, h, seed=100 + seed, noise_V=2e-3)
        P, H = k * c * ds, c * (dh - ds)
        d = dc_compliance(compliance_spectrum(P, three_halves_power(H)[0], FS, sp.contact_constant))
        vals.append(d.J0_per_Pa)
        ses.append(d.stderr_per_Pa)
    ratio = np.std(vals, ddof=1) / np.mean(ses)
    print(f"DC J0: MC scatter / stated stderr = {ratio:.3f}")
    assert abs(np.mean(vals) / T2.J0_per_Pa - 1) < 3 * np.mean(ses) / T2.J0_per_Pa
    assert abs(ratio - 1) < 0.25, ratio


@pytest.mark.slow
def test_dc_constraint_is_closer_to_the_truth():
    """Conditioning the joint fit on the DC-identity J0 beats the plain fit against Table II."""
    p, h = make_record(duration_s=1.0)
    truth = params(T2)
    err = {False: [], True: []}
    for seed in range(8):
        ds, dh = make_deflections(p, h, seed=seed, noise_V=2e-3)
        for con in (False, True):
            fit = FitOptions(order=4, paper=False, dc_constraint=con)
            r = analyze_deflections(ds, dh, FS, CalibrationInputs(CAL), fit=fit)
            assert r.dc_constrained is con
            err[con].append(params(r.series) / truth - 1)
    rms = {k: np.sqrt(np.mean(np.square(v), axis=0)) for k, v in err.items()}
    print("rms rel. error plain:", np.round(rms[False], 5), "constrained:", np.round(rms[True], 5))
    assert rms[True][0] < 0.1 * rms[False][0]  # J0 (relaxed modulus): the DC bin is far sharper
    assert np.all(rms[True] <= 1.05 * rms[False])  # and nothing gets worse


def test_dc_constraint_amplifies_a_contact_point_error():
    """Why the constraint is off by default: a 5 % static-indentation error (contact point)
    biases the DC J0 directly, and the constrained fit is then further from the truth."""
    p, h = make_record(duration_s=1.0)
    ds, dh = make_deflections(p, h, seed=1, noise_V=2e-3)
    dh = dh + 0.05 * h.mean() / CAL.sensitivity_m_per_V
    err = {}
    for con in (False, True):
        fit = FitOptions(order=4, paper=False, dc_constraint=con)
        r = analyze_deflections(ds, dh, FS, CalibrationInputs(CAL), fit=fit)
        err[con] = abs(r.relaxed_modulus_Pa / T2.relaxed_modulus_Pa - 1)
    print(f"relaxed modulus error, 5 % contact error: plain {err[False]:.4f}, DC {err[True]:.4f}")
    assert err[True] > 1.5 * err[False]
