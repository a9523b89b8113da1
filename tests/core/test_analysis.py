"""End-to-end analysis (records -> moduli) and its input validation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from nbvs_ros.core.identification.analysis import (
    AnalysisInputError,
    CalibrationInputs,
    FitOptions,
    SpectrumOptions,
    StaticOptions,
    analyze_deflections,
    analyze_records,
    grouped_options,
    make_calibration,
    make_tip,
)
from nbvs_ros.core.model.rig import TABLE_II_AVERAGE, Calibration
from tests.core.test_compliance import FS, make_deflections, make_record

T2 = TABLE_II_AVERAGE
TRUTH = np.r_[T2.J0_per_Pa, T2.J_per_Pa, T2.tau_s]


def params(s) -> np.ndarray:
    return np.r_[s.J0_per_Pa, s.J_per_Pa, s.tau_s]


@pytest.fixture(scope="module")
def record():
    return make_record()


@pytest.fixture(scope="module")
def deflections(record):
    return make_deflections(*record, seed=3)


def test_analyze_deflections_recovers_table_ii(deflections):
    ds, dh = deflections
    res = analyze_deflections(ds, dh, FS, CalibrationInputs(Calibration()))
    assert res.fit.order == 4  # chosen by BIC
    err = params(res.series) / TRUTH - 1
    assert np.all(np.abs(err) < 0.03), err
    assert res.instantaneous_modulus_Pa == pytest.approx(T2.instantaneous_modulus_Pa, rel=5e-3)
    assert res.relaxed_modulus_Pa == pytest.approx(T2.relaxed_modulus_Pa, rel=5e-3)
    assert 0 < res.instantaneous_modulus_stderr_Pa < 0.01 * res.instantaneous_modulus_Pa
    assert 0 < res.relaxed_modulus_stderr_Pa < 0.01 * res.relaxed_modulus_Pa
    assert res.paper_fit is not None and res.paper_fit.order == 4
    assert res.creep_time_s[0] == 0.0
    assert res.creep_J_per_Pa[0] == pytest.approx(res.series.J_instantaneous_per_Pa)
    assert res.creep_J_per_Pa[-1] == pytest.approx(res.series.J0_per_Pa, rel=1e-3)
    # the paper's case: h/R = 2.8 is far outside the paraboloid law
    # (core/identification/validity.py)
    assert [w.code for w in res.warnings] == ["hertz_large_indentation"]
    d = json.loads(json.dumps(res.to_dict()))
    assert d["order"] == 4 and len(d["prony"]["tau"]) == 4
    assert d["paper"]["imag"]["J0"] is None


def test_paper_method_is_main_fit(record):
    p, h = record
    res = analyze_records(p, h, FS, fit=FitOptions(order=4, method="paper"))
    assert res.fit is res.paper_fit and res.fit.method == "paper"
    np.testing.assert_allclose(params(res.series), TRUTH, rtol=1e-3)


def test_self_consistent_static_recovers_offset(deflections, record):
    _, h = record
    ds, dh = deflections
    cal = Calibration()
    offset_V = 0.7 * h.min() / cal.sensitivity_m_per_V  # hard-run contact point unknown
    res = analyze_deflections(
        ds,
        dh - offset_V,
        FS,
        CalibrationInputs(cal),
        fit=FitOptions(order=4),
        static=StaticOptions("self_consistent"),
    )
    assert res.static is not None and res.static.converged
    assert res.static_offset_m == pytest.approx(offset_V * cal.sensitivity_m_per_V, rel=2e-3)
    err = params(res.series) / TRUTH - 1
    assert np.all(np.abs(err) < 0.03), err
    assert res.relaxed_modulus_Pa == pytest.approx(T2.relaxed_modulus_Pa, rel=5e-3)


def test_clip_mode_counts_and_warns(record):
    p, h = record
    h2 = h.copy()
    h2[:3] = -1e-12
    res = analyze_records(
        p, h2, FS, fit=FitOptions(order=4, paper=False), static=StaticOptions(negative="clip")
    )
    assert res.n_clipped == 3 and any(
        w.code == "indentation_clipped" and "3 negative" in w.message for w in res.warnings
    )


# --------------------------------------------------------------------------- bad input

SHORT = np.full(100, 1e-9)


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"force_N": "nan"}, "force has 1 non-finite samples .*index 5"),
        ({"indentation_m": "inf"}, "indentation has 1 non-finite"),
        ({"force_N": SHORT, "indentation_m": SHORT}, "only 100 samples"),
        ({"force_N": "negative"}, "force is never positive"),
        ({"force_N": "mean_negative"}, "mean force .* not positive"),
        ({"indentation_m": "shorter"}, "force has 4096 samples but indentation has 4000"),
        ({"sample_rate_Hz": -1.0}, "sample rate must be a positive"),
        ({"sample_rate_Hz": 0.0}, "sample rate must be a positive"),
        ({"cutoff_Hz": 30_000.0}, "not below the Nyquist frequency 25000 Hz"),
        ({"cutoff_Hz": 20.0}, "too short for the band"),
        ({"indentation_m": "negative"}, "indentation is negative in 1 samples"),
        ({"method": "nlinfit"}, "unknown method"),
        ({"order": 0}, "order must be an integer"),
        ({"static": "guess"}, "unknown static mode"),
        ({"indentation_m": "zero"}, "indentation is 0 in every sample"),
    ],
)
def test_bad_input_messages(kwargs, pattern):
    rng = np.random.default_rng(0)
    n = 4096
    args = {
        "force_N": 3e-9 + 0.5e-9 * rng.standard_normal(n),
        "indentation_m": 1.5e-7 + 1e-8 * rng.standard_normal(n),
        "sample_rate_Hz": FS,
    }
    records = ("force_N", "indentation_m", "sample_rate_Hz")
    for key, v in kwargs.items():
        if key in ("force_N", "indentation_m") and isinstance(v, str):
            a = args[key].copy()
            if v == "nan":
                a[5] = np.nan
            elif v == "inf":
                a[7] = np.inf
            elif v == "negative" and key == "force_N":
                a = -np.abs(a)
            elif v == "negative":
                a[11] = -1e-9
            elif v == "mean_negative":
                a = a - 4e-9
            elif v == "shorter":
                a = a[:4000]
            elif v == "zero":  # d_H - d_S of one run with itself
                a = np.zeros_like(a)
            args[key] = a
        else:
            args[key] = v
    with pytest.raises(AnalysisInputError, match=pattern) as info:
        options = {k: v for k, v in args.items() if k not in records}
        analyze_records(*(args[k] for k in records), **grouped_options(**options))
    msg = str(info.value)
    assert "\n" not in msg and ":" in msg  # one line, problem then fix


def test_bad_constants_and_deflections():
    with pytest.raises(AnalysisInputError, match="tip radius -5.7e-08 m is outside the AFM range"):
        make_tip(-57e-9, 0.5)
    with pytest.raises(AnalysisInputError, match="Poisson ratio"):
        make_tip(57e-9, 0.7)
    with pytest.raises(AnalysisInputError, match="spring constant must be > 0"):
        make_calibration(0.0, 85e-9)
    with pytest.raises(AnalysisInputError, match="sensitivity must be > 0"):
        make_calibration(0.065, -1.0)
    with pytest.raises(AnalysisInputError, match="soft deflection has 10 samples but hard"):
        analyze_deflections(np.ones(10), np.ones(11), FS)
    with pytest.raises(AnalysisInputError, match="hard deflection has 1 non-finite"):
        analyze_deflections(np.ones(10), np.r_[np.ones(9), np.nan], FS)
    assert issubclass(AnalysisInputError, ValueError)


def test_grouped_options_put_each_flat_name_in_its_group():
    cal = Calibration()
    groups = grouped_options(
        order=4, cutoff_Hz=2000.0, static="self_consistent", negative="clip", calibration=cal
    )
    assert groups == {
        "fit": FitOptions(order=4),
        "spectrum": SpectrumOptions(cutoff_Hz=2000.0),
        "static": StaticOptions(mode="self_consistent", negative="clip"),
        "calibration": CalibrationInputs(calibration=cal),
    }
    with pytest.raises(AnalysisInputError, match="unknown analysis option 'mode'"):
        grouped_options(mode="given")
