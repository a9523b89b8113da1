"""Static hold: the least-squares gain and contact offset, and the three hold outcomes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from nbvs_ros.core.control.hold import (
    HoldError,
    HoldPlan,
    evaluate_hold,
    hold_fit,
    hold_plan,
    static_gain_from_hold,
)


def test_static_gain_from_hold() -> None:
    assert static_gain_from_hold([1.0, 3.0], [2.0, 6.0]) == pytest.approx(2.0)


def test_hold_fit_validation() -> None:
    with pytest.raises(ValueError, match="at least 2 different drive levels"):
        hold_fit([1.0, 1.0], [2.0, 3.0])
    with pytest.raises(ValueError, match="did not respond"):
        hold_fit([1.0, 2.0], [3.0, 3.0])


# ------------------------------------------------------------------------- hold outcomes


def _hold_force(cfg, plan):
    from nbvs_ros.core.physics.plant import simulate_run

    rec = simulate_run(cfg, "soft", plan.waveform_V, preroll_s=0.0)
    kc = cfg.calibration.spring_constant_N_per_m * cfg.calibration.sensitivity_m_per_V
    return kc * rec.photodiode_V


def _step_means(plan: HoldPlan, f: np.ndarray) -> np.ndarray:
    n = plan.step_samples
    return np.array([f[i * n + n // 2 : (i + 1) * n].mean() for i in range(plan.levels_V.size)])


def test_hold_on_a_sample_softer_than_the_hold_range() -> None:
    """Table II compliance x 5 (5^(2/3) ~ 2.9x the indentation): 40 V cannot reach 3 nN."""
    from nbvs_ros.core.model.rig import TABLE_II_AVERAGE as T
    from nbvs_ros.core.physics.plant import PlantConfig

    soft = dataclasses.replace(
        T, J0_per_Pa=5 * T.J0_per_Pa, J_per_Pa=tuple(5 * j for j in T.J_per_Pa)
    )
    cfg = PlantConfig(seed=0, prony=soft)
    plan = hold_plan(40.0)
    f = _hold_force(cfg, plan)
    means = _step_means(plan, f)
    assert 0.5e-9 < means[-1] < 3e-9  # by hand: the force rose, but not to the preload
    with pytest.raises(HoldError) as info:
        evaluate_hold(plan, f, 3e-9)
    assert info.value.kind == "too_soft"
    msg = str(info.value)
    assert msg.startswith(
        "sample softer than the hold range allows: raise hold_max_v (now 40 V) or lower the preload"
    )
    assert "not in contact" not in msg
    assert f"rose to {means[-1]:.3g} N at 40 V" in msg
    # the advice works: a 60 V hold on the same sample reaches the preload
    plan60 = hold_plan(60.0, 31)
    res = evaluate_hold(plan60, _hold_force(cfg, plan60), 3e-9)
    assert res.static_gain_N_per_V > 0 and res.mean_force_N.max() > 3e-9


def test_hold_without_contact() -> None:
    """The surface 1 um beyond the piezo's 40 V x 10 nm/V travel: no force rise at all."""
    from nbvs_ros.core.physics.plant import PlantConfig

    plan = hold_plan(40.0)
    f = _hold_force(PlantConfig(seed=0, surface_position_m=1e-6), plan)
    assert np.ptp(_step_means(plan, f)) < 1e-12  # by hand: noise only
    with pytest.raises(HoldError, match="the tip is not in contact") as info:
        evaluate_hold(plan, f, 3e-9)
    assert info.value.kind == "no_contact"
    assert "softer" not in str(info.value)


def test_hold_outcomes_on_synthetic_staircases() -> None:
    plan = HoldPlan(np.linspace(0.0, 40.0, 5), 100)
    rng = np.random.default_rng(0)
    noise = 3e-12 * rng.standard_normal(plan.levels_V.size * 100)
    flat = noise.copy()
    with pytest.raises(HoldError, match="not in contact") as info:
        evaluate_hold(plan, flat, 3e-9)
    assert info.value.kind == "no_contact"
    rising = 0.05e-9 * plan.waveform_V + noise  # up to 2 nN
    with pytest.raises(HoldError, match=r"raise hold_max_v \(now 40 V\)") as info:
        evaluate_hold(plan, rising, 3e-9)
    assert info.value.kind == "too_soft"
    assert "about 60 V by a linear extrapolation" in str(info.value)  # 3 nN / 0.05 nN/V
    fine = 0.1e-9 * plan.waveform_V + noise  # up to 4 nN
    res = evaluate_hold(plan, fine, 3e-9)
    assert res.static_gain_N_per_V == pytest.approx(0.1e-9, rel=1e-2)
    with pytest.raises(ValueError, match="must be > 0"):
        evaluate_hold(plan, fine, 0.0)
