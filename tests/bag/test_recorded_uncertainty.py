"""Calibration stderrs recorded in the nodes' parameters (bag re-analysis)."""

from __future__ import annotations

from nbvs_ros.bag.session import recorded_uncertainty


def test_recorded_parameters_become_the_budget_inputs():
    params = {
        "deflection_sensor": {
            "spring_constant_n_per_m": 0.065,
            "spring_constant_stderr_n_per_m": 0.004,
            "sensitivity_stderr_m_per_v": 0.0,  # default: unknown
        },
        "compliance_estimator": {"tip_radius_stderr_m": 5e-9, "poisson_ratio_stderr": 0.02},
    }
    u, warnings = recorded_uncertainty(params)
    assert warnings == []
    assert u.spring_constant_stderr_N_per_m == 0.004
    assert u.sensitivity_stderr_m_per_V is None
    assert u.size_stderr == 5e-9 and u.poisson_ratio_stderr == 0.02


def test_old_bags_and_bad_values():
    u, warnings = recorded_uncertainty({"deflection_sensor": {}, "compliance_estimator": "x"})
    assert not u.any_known and warnings == []
    u, warnings = recorded_uncertainty({"compliance_estimator": {"tip_radius_stderr_m": -1.0}})
    assert u.size_stderr is None
    assert len(warnings) == 1 and "tip_radius_stderr_m" in warnings[0]
