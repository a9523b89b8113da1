"""An AnalysisResult's budget, DC J0 and validity warnings reach the PronySeries message and
the session JSON (what the live estimator publishes and the bag records)."""

from __future__ import annotations

import math

from nbvs_msgs.msg import ComplianceSpectrum, PronySeries

from nbvs_ros.core.identification.analysis import analyze_records, grouped_options
from nbvs_ros.core.identification.uncertainty import CalibrationUncertainty
from nbvs_ros.core.model.rig import Tip
from nbvs_ros.core.physics.synthetic import synthetic_record
from nbvs_ros.msgconv import prony_message, set_prony_result, warnings_of
from nbvs_ros.session.results import uncertainty_keys


def _paper_case(**kw):
    force, h = synthetic_record(duration_s=1.0)  # the paper's preload on R = 57 nm: h/R ~ 2.8
    return analyze_records(force, h, 50_000.0, Tip(), **grouped_options(order=4, **kw))


def test_warnings_and_budget_travel_in_the_message():
    result = _paper_case(uncertainty=CalibrationUncertainty(size_stderr=0.1 * 57e-9))
    msg = prony_message(result.fit.series, result.fit.method, "s1", result.fit.rms_residual)
    assert isinstance(msg, PronySeries)
    set_prony_result(msg, result)
    got = warnings_of(msg)
    assert {"code", "message"} == set(got[0])
    assert "hertz_large_indentation" in [w["code"] for w in got]
    assert [w["code"] for w in got] == [w.code for w in result.warnings]
    assert msg.indenter == "paraboloid"
    # A 10 % tip-radius error moves every J by half of it (J ~ sqrt(R)): the moduli's
    # calibration stderr is 5 % of each modulus, the closed form of the budget.
    keys = uncertainty_keys(msg)
    for name in ("instantaneous", "relaxed"):
        modulus = getattr(msg, f"{name}_modulus_pa")
        assert math.isclose(
            keys[f"{name}_modulus_calibration_stderr_Pa"], 0.05 * modulus, rel_tol=1e-6
        )
    assert math.isfinite(msg.j0_dc_per_pa) and abs(msg.j0_dc_per_pa / 9.11e-6 - 1) < 0.01


def test_session_rheology_blocks_from_the_messages():
    """The session summary's rheology/relaxation blocks, built from the estimator's messages,
    agree with the closed forms of the true series and with analyze's blocks (one builder);
    the message has no covariance, so no stderr arrays, but the calibration part (J ~ sqrt(R):
    a 10 % radius error is 5 % on every J, hence on E', E'' and E(t))."""
    import numpy as np

    from nbvs_ros.core.model.rig import TABLE_II_AVERAGE as S
    from nbvs_ros.msgconv import prony_series, spectrum_message
    from nbvs_ros.session.results import session_rheology
    from tests.helpers import rheology_truth as truth

    result = _paper_case(uncertainty=CalibrationUncertainty(size_stderr=0.1 * 57e-9))
    msg = prony_message(result.fit.series, result.fit.method, "s1", result.fit.rms_residual)
    set_prony_result(msg, result)
    assert prony_series(msg) == result.fit.series
    got = session_rheology(msg, spectrum_message(result.spectrum, "s1"))
    rh, rel = got["rheology"], got["relaxation"]
    E = truth.complex_modulus(S.J0_per_Pa, S.J_per_Pa, S.tau_s, np.asarray(rh["frequency_Hz"]))
    assert truth.max_rel_error(rh["storage_modulus_Pa"], E.real) < 0.01
    assert truth.max_rel_error(rh["loss_modulus_Pa"], E.imag) < 0.01
    assert truth.max_rel_error(rh["tan_delta"], E.imag / E.real) < 0.01
    Et = truth.relaxation_modulus(S.J0_per_Pa, S.J_per_Pa, S.tau_s, np.asarray(rel["time_s"]))
    assert truth.max_rel_error(rel["modulus_Pa"], Et) < 0.01
    for block in (rh, rel):
        assert block["stderr_basis"] == "unavailable"
        assert math.isclose(block["calibration_relative_stderr"], 0.05, rel_tol=1e-6)
    assert rh["loss_modulus_stderr_Pa"] is None and rel["modulus_stderr_Pa"] is None
    ref = result.rheology_blocks()  # analyze's blocks: the same numbers, plus stderrs
    assert ref["rheology"]["storage_modulus_Pa"] == rh["storage_modulus_Pa"]
    assert ref["relaxation"]["modulus_Pa"] == rel["modulus_Pa"]
    assert ref["rheology"]["stderr_basis"] == "fit_covariance"
    # an empty spectrum (no band): no blocks rather than an exception in the summary
    empty = session_rheology(msg, ComplianceSpectrum())
    assert empty == {"rheology": None, "relaxation": None}
