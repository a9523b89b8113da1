"""The demo's session JSON and report carry the validity warnings and the moduli's standard
errors (they were missing on the ROS path before)."""

from __future__ import annotations

import json

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_demo_json_and_report_carry_warnings_and_stderrs(demo_run):
    _work, result, _bag, report = demo_run
    codes = [w["code"] for w in result["warnings"]]
    # The paper's preload on R = 57 nm indents ~2.8 R: far outside Hertz.
    assert "hertz_large_indentation" in codes, result["warnings"]
    assert all(set(w) == {"code", "message"} for w in result["warnings"])
    assert result["indenter"] == "paraboloid"
    for name in ("instantaneous", "relaxed"):
        se = result[f"{name}_modulus_stderr_Pa"]
        assert se is not None and 0 < se < 0.01 * result[f"{name}_modulus_Pa"]
        assert f"{name}_modulus_total_stderr_Pa" in result
    # No calibration stderrs are configured by default: the budget names what it left out.
    assert "spring_constant" in result["unknown_calibration_sources"]
    results = json.loads((report.parent / "results.json").read_text())
    assert "hertz_large_indentation" in [w["code"] for w in results["warnings"]]
    assert "hertz_large_indentation" in report.read_text()
