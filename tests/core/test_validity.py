"""Validity checks (core/identification/validity.py) and their wiring into the analysis.

Truths: exact periodic Lee-Radok records (core/physics/synthetic.py), closed-form ratios of sine
records, Table II's series evaluated in closed form, and the elastic Hertz scaling
h ~ R^(-1/3) of the indentation under a given force.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from nbvs_ros.core.identification.analysis import (
    AnalysisInputError,
    FitOptions,
    analyze_records,
    make_tip,
)
from nbvs_ros.core.identification.validity import (
    AnalysisWarning,
    check_hertz_large_indentation,
    check_loss_of_contact,
    check_low_coherence,
    check_moduli,
    check_nonlinear_excitation,
    check_record_length,
    check_units,
    constant_input_problem,
    supported_order,
)
from nbvs_ros.core.model.prony import PronySeries
from nbvs_ros.core.model.rig import TABLE_II_AVERAGE, Tip
from nbvs_ros.core.physics.synthetic import synthetic_record

FS = 50_000.0
T2 = TABLE_II_AVERAGE


def codes(ws):
    return [w.code for w in ws]


@pytest.fixture(scope="module")
def paper_record():
    return synthetic_record(duration_s=1.0, seed=3)


def test_warning_object_layout():
    w = AnalysisWarning("loss_of_contact", "force <= 0 in 3 samples")
    assert w.to_dict() == {"code": "loss_of_contact", "message": "force <= 0 in 3 samples"}
    assert str(w) == "[loss_of_contact] force <= 0 in 3 samples"
    with pytest.raises(AttributeError):
        w.code = "x"  # type: ignore[misc]


def test_paper_case_warns_hertz_with_h_over_R(paper_record):
    p, h = paper_record
    ratio = h.mean() / 57e-9  # the paper's preload on R = 57 nm: about 160 nm, 2.8 R
    assert 2.5 < ratio < 3.1
    res = analyze_records(p, h, FS, fit=FitOptions(order=4, paper=False))
    hz = [w for w in res.warnings if w.code == "hertz_large_indentation"]
    assert len(hz) == 1
    assert f"h/R = {ratio:.2g}" in hz[0].message and "cone" in hz[0].message
    assert f"{h.mean() * 1e9:.4g} nm" in hz[0].message


def test_small_indentation_paraboloid_gives_no_warning():
    # elastic Hertz scaling: the same force on R = 10 um indents (57e-9 / 1e-5)^(1/3) as deep
    tip = Tip(radius_m=1e-5)
    p, h = synthetic_record(duration_s=1.0, tip=tip, seed=4)
    p0, h0 = synthetic_record(duration_s=1.0, seed=4)
    assert h.mean() == pytest.approx(h0.mean() * (57e-9 / 1e-5) ** (1 / 3), rel=1e-9)
    assert h.mean() / tip.radius_m < 0.05
    res = analyze_records(p, h, FS, tip, fit=FitOptions(paper=False))
    assert res.warnings == ()
    assert res.relaxed_modulus_Pa == pytest.approx(T2.relaxed_modulus_Pa, rel=5e-3)
    # only the paraboloid is limited to h << R
    assert check_hertz_large_indentation(h0, 57e-9, geometry="cone") == []


def test_hertz_threshold_is_one_tenth_of_R():
    R = 100e-9
    assert check_hertz_large_indentation(np.full(10, 9.9e-9), R) == []
    assert codes(check_hertz_large_indentation(np.full(10, 10.1e-9), R)) == [
        "hertz_large_indentation"
    ]


def test_loss_of_contact_counts_and_runs():
    p = np.full(100, 1e-9)
    p[[3, 50, 60]] = [0.0, -1e-10, 0.0]
    (w,) = check_loss_of_contact(p)
    assert w.code == "loss_of_contact" and "3 of 100 samples" in w.message
    (w,) = check_loss_of_contact(p, runs={"soft": p, "it2": np.r_[p[:10], -1.0]})
    assert "3 of 100 samples in run soft" in w.message
    assert "2 of 11 samples in run it2" in w.message  # p[3] = 0 and the -1
    assert check_loss_of_contact(np.abs(p) + 1e-12) == []


def test_nonlinear_excitation_closed_form_ratios():
    t = np.arange(10_000) / FS
    s = np.sin(2 * np.pi * 50 * t)  # 50 whole periods: rms of a sin(.) is a / sqrt(2)
    h = 1e-7 * (1 + 0.1 * s)
    assert check_nonlinear_excitation(3e-9 * (1 + 0.3 * s), h) == []  # 0.212
    (w,) = check_nonlinear_excitation(3e-9 * (1 + 0.5 * s), h)  # 0.354
    assert w.code == "nonlinear_excitation" and "0.35" in w.message
    (w,) = check_nonlinear_excitation(3e-9 * (1 + 0.1 * s), 1e-7 * (1 + 0.4 * s))  # h: 0.283
    assert "0.28" in w.message


def test_low_coherence_noise_free_vs_noisy(paper_record):
    p, h = paper_record
    h32 = h**1.5
    band = (3.0, 4500.0)
    assert check_low_coherence(p, h32, FS, band) == []  # linear and noise-free: gamma^2 = 1
    rng = np.random.default_rng(1)
    noisy = h32 + 5.0 * np.std(h32) * rng.normal(size=h32.size)  # SNR 1/25 in every bin
    (w,) = check_low_coherence(p, noisy, FS, band)
    assert w.code == "low_coherence" and "below 0.5" in w.message


def test_supported_order_one_per_decade_plus_one():
    assert supported_order((0.5, 4500.0)) == 4  # the paper: 4 taus in 3.95 decades
    assert supported_order((300.0, 4500.0)) == 2
    assert supported_order((1.0, 10.0)) == 2
    assert supported_order((1.0, 5.0)) == 1


def test_record_length_criteria_on_table_ii():
    assert check_record_length(T2, 6.0, 0.5) == []  # 6 s record: 0.14 % from J0 at 0.5 Hz
    (w,) = check_record_length(T2, 0.1)  # 0.1 s < 5 x 25.3 ms
    assert w.code == "record_too_short" and "0.0253 s" in w.message
    # at 15 Hz Re jwJ is 21 % from J0 (closed form of Table II's series)
    re15 = np.real(T2.scaled_complex(np.array([2 * np.pi * 15.0])))[0]
    assert abs(re15 / T2.J0_per_Pa - 1) > 0.2
    (w,) = check_record_length(T2, 6.0, 15.0)
    assert "relaxed plateau" in w.message
    twins = PronySeries(J0_per_Pa=9e-6, J_per_Pa=(-1e-6, -1e-6), tau_s=(1e-3, 1.1e-3))
    (w,) = check_record_length(twins, 6.0)
    assert "coincide" in w.message


def test_short_record_caps_order_and_warns():
    p, h = synthetic_record(duration_s=0.01, seed=2)  # band 300-4500 Hz: 1.2 decades
    res = analyze_records(p, h, FS, fit=FitOptions(paper=False))
    assert res.fit.order <= 2
    assert "record_too_short" in codes(res.warnings)
    res = analyze_records(
        p, h, FS, fit=FitOptions(order=4, paper=False)
    )  # explicit: kept, but flagged
    assert res.fit.order == 4
    assert any("order 4 exceeds the 2 terms" in w.message for w in res.warnings)


def test_units_nN_and_nm(paper_record):
    p, h = paper_record
    res = analyze_records(p * 1e9, h, FS, fit=FitOptions(order=4, paper=False))  # nN written as N
    msgs = [w.message for w in res.warnings if w.code == "implausible_units"]
    assert any("nN written as N" in m for m in msgs)
    assert any("outside 1 Pa - 1 TPa" in m for m in msgs)
    res = analyze_records(p, h * 1e9, FS, fit=FitOptions(order=4, paper=False))  # nm written as m
    msgs = [w.message for w in res.warnings if w.code == "implausible_units"]
    assert any("nm written as m" in m for m in msgs)
    assert check_units(p, h) == []
    assert check_units(p, h * 1e-4) and "atomic" in check_units(p, h * 1e-4)[0].message


def test_moduli_range():
    assert check_moduli(T2.instantaneous_modulus_Pa, T2.relaxed_modulus_Pa) == []
    assert codes(check_moduli(1e6, -2e3)) == ["implausible_units"]
    assert codes(check_moduli(2e12, 1e6)) == ["implausible_units"]
    assert codes(check_moduli(float("inf"), 1e6)) == ["implausible_units"]


def test_constant_input_refused(paper_record):
    p, h = paper_record
    assert constant_input_problem(p, h) is None
    with pytest.raises(AnalysisInputError, match="force is constant"):
        analyze_records(np.full(p.size, 3e-9), h, FS)
    with pytest.raises(AnalysisInputError, match="indentation is constant"):
        analyze_records(p, np.full(p.size, 1.6e-7), FS)


def test_absurd_magnitudes_refused(paper_record):
    p, h = paper_record
    with pytest.raises(AnalysisInputError, match="beyond 1e\\+30"):
        analyze_records(np.full(p.size, 1e300), h, FS)


@pytest.mark.parametrize("radius", [float("inf"), 1.0, 1e-3, 1e-10, 0.0])
def test_tip_radius_bounded_to_afm_range(radius):
    with pytest.raises(AnalysisInputError, match="outside the AFM range"):
        make_tip(radius, 0.5)


def test_tip_radius_range_accepts_sharp_and_colloidal():
    assert make_tip(2e-9, 0.5).radius_m == 2e-9
    assert make_tip(5e-5, 0.3).radius_m == 5e-5


def test_to_dict_warnings_are_code_message_objects(paper_record):
    p, h = paper_record
    res = analyze_records(p, h, FS, fit=FitOptions(order=4, paper=False))
    d = json.loads(json.dumps(res.to_dict()))
    assert d["warnings"] == [{"code": w.code, "message": w.message} for w in res.warnings]
    assert res.warning_messages == tuple(w.message for w in res.warnings)
