"""An AnalysisResult's budget, DC J0 and validity warnings reach the PronySeries message and
the session JSON (what the live estimator publishes and the bag records)."""

from __future__ import annotations

import math

from nbvs_msgs.msg import PronySeries

from nbvs_ros.core.analysis import analyze_records
from nbvs_ros.core.rig import Tip
from nbvs_ros.core.synthetic import synthetic_record
from nbvs_ros.core.uncertainty import CalibrationUncertainty
from nbvs_ros.msgconv import prony_message, set_prony_result, warnings_of
from nbvs_ros.session.results import uncertainty_keys


def _paper_case(**kw):
    force, h = synthetic_record(duration_s=1.0)  # the paper's preload on R = 57 nm: h/R ~ 2.8
    return analyze_records(force, h, 50_000.0, Tip(), order=4, **kw)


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
