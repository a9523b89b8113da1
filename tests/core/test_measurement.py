"""The paper's session on the simulated rig, Table II (average column) as the truth."""

from __future__ import annotations

import numpy as np
import pytest

from nbvs_ros.core.approach import evaluate_hold, hold_plan
from nbvs_ros.core.measurement import simulate_measurement
from nbvs_ros.core.plant import PlantConfig
from nbvs_ros.core.rig import TABLE_II_AVERAGE as TRUTH


@pytest.fixture(scope="module")
def session():
    # Paper rig: 0.5 mV photodiode noise (PlantConfig default), 4.5 kHz / 6 s / 50 kHz.
    cfg = PlantConfig(seed=7)
    assert cfg.noise_V_rms == pytest.approx(0.5e-3)
    return simulate_measurement(cfg, order=4)


def test_miic_tracking_by_iteration_5(session):
    hist = {r.iteration: r for r in session.learn.history}
    assert 5 in hist, f"learner stopped before iteration 5: {list(hist)}"
    best_e2 = min(hist[k].e2_percent for k in range(1, 6))
    best_einf = min(hist[k].einf_percent for k in range(1, 6))
    assert best_e2 <= 1.0
    assert best_einf <= 3.0
    # The first iteration is the uncompensated u_0 = alpha z_d: far off, as in Table I.
    assert hist[1].e2_percent > 5.0


def test_prony_parameters_within_3_percent(session):
    s = session.analysis.series
    assert s.order == 4
    np.testing.assert_allclose(s.J0_per_Pa, TRUTH.J0_per_Pa, rtol=0.03)
    np.testing.assert_allclose(s.J_per_Pa, TRUTH.J_per_Pa, rtol=0.03)
    np.testing.assert_allclose(s.tau_s, TRUTH.tau_s, rtol=0.03)


def test_moduli_within_half_percent(session):
    a = session.analysis
    # 1/J(0) = 1/(J0 + sum J_i) = 617.3 kPa and 1/J0 = 109.8 kPa for Table II.
    assert a.instantaneous_modulus_Pa == pytest.approx(1 / 1.62e-6, rel=0.005)
    assert a.relaxed_modulus_Pa == pytest.approx(1 / 9.11e-6, rel=0.005)


def test_paper_method_reported_beside(session):
    p = session.analysis.paper_fit
    assert p is not None and p.method == "paper"
    # Separate real/imaginary fits, averaged: same truth, looser tolerance (FACTS: ~2x worse).
    np.testing.assert_allclose(p.series.tau_s, TRUTH.tau_s, rtol=0.1)


def test_hold_finds_the_soft_operating_point():
    """The static gain of the hold matches the Hertz slope dP/du at the preload."""
    from nbvs_ros.core.plant import simulate_run

    cfg = PlantConfig(seed=3, noise_V_rms=0.0)
    plan = hold_plan()
    rec = simulate_run(cfg, "soft", plan.waveform_V, preroll_s=0.0)
    preload = 3e-9
    res = evaluate_hold(plan, rec.force_N, preload)
    # Relaxed Hertz: delta = P/k + (C1 J0 P)^(2/3); d(delta)/dP at P = 3 nN, 10 nm/V piezo.
    k, C1, J0 = 0.065, cfg.tip.C1_per_sqrt_m, TRUTH.J0_per_Pa
    ddelta_dP = 1 / k + (2 / 3) * (C1 * J0) ** (2 / 3) * preload ** (-1 / 3)
    expected_gain = 10e-9 / ddelta_dP
    # Hysteresis and finite step spacing make the chord differ from the tangent a little.
    assert res.static_gain_N_per_V == pytest.approx(expected_gain, rel=0.15)
