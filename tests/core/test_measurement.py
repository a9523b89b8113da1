"""The paper's session on the simulated rig, Table II (average column) as the truth."""

from __future__ import annotations

import numpy as np
import pytest

from nbvs_ros.core.control.hold import evaluate_hold, hold_plan
from nbvs_ros.core.control.measurement import simulate_measurement
from nbvs_ros.core.model.rig import TABLE_II_AVERAGE as TRUTH
from nbvs_ros.core.physics.plant import PlantConfig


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
    from nbvs_ros.core.physics.plant import simulate_run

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


# ------------------------------------------------------------------------- learning on the rig


def _sim_play(cfg: PlantConfig, forces: dict, internal: dict | None = None):
    """The ``play`` of simulate_measurement: measured force K_t C_t V (N) of each run."""
    from nbvs_ros.core.physics.plant import simulate_run

    kc = cfg.calibration.spring_constant_N_per_m * cfg.calibration.sensitivity_m_per_V

    def play(u, surface, label):
        run = 0 if label == "hold" else int(label[2:])
        rec = simulate_run(
            cfg, surface, u, preroll_s=0.0 if label == "hold" else 1.0, run_index=run
        )
        forces[label] = kc * rec.photodiode_V
        if internal is not None:
            internal[label] = rec.force_N
        return forces[label]

    return play


def _e2_ac(z: np.ndarray, zd: np.ndarray) -> float:
    """AC-part E2 (%) by hand: ||z - z_d||_2 / ||z_d - mean(z_d)||_2."""
    return float(100 * np.sqrt(np.sum((z - zd) ** 2) / np.sum((zd - zd.mean()) ** 2)))


def test_target_e2_stops_on_the_ac_part():
    """`--target-e2 5`: stop at the first iteration whose AC-part E2 (not the whole-signal E2,
    ~6x smaller with the 3 nN preload) is <= 5 %."""
    from nbvs_ros.core.control.measurement import learn_input
    from nbvs_ros.core.control.miic import MIICConfig
    from nbvs_ros.core.control.trajectory import band_limited_white_noise

    cfg = PlantConfig(seed=0)
    zd = band_limited_white_noise()
    forces: dict = {}
    res = learn_input(
        _sim_play(cfg, forces), zd, MIICConfig(max_iterations=6, target_e2_percent=5.0)
    )
    ac = [_e2_ac(forces[f"it{k:02d}"], zd) for k in range(1, len(res.history) + 1)]
    np.testing.assert_allclose([r.e2_ac_percent for r in res.history], ac, rtol=1e-9)
    assert res.stop_reason == "target"
    assert ac[-1] <= 5.0 and all(a > 5.0 for a in ac[:-1])
    # the diluted whole-signal E2 was below 5 % already one iteration earlier
    e = forces[f"it{len(ac) - 1:02d}"] - zd
    assert 100 * np.linalg.norm(e) / np.linalg.norm(zd) < 5.0
    assert res.best_index == len(ac) - 1


def test_default_run_is_the_same_with_either_metric():
    """Same numerator: stall, divergence and the best input do not depend on the metric, so the
    default run (target 0) learns the same input bit for bit as with the whole-signal E2."""
    from nbvs_ros.core.control.miic import MIICConfig

    a = simulate_measurement()
    cfg = PlantConfig(seed=0)
    whole = MIICConfig(
        sample_rate_Hz=cfg.sample_rate_Hz,
        max_iterations=6,
        target_e2_percent=0.0,
        convergence_metric="e2",
    )
    b = simulate_measurement(miic=whole)
    assert [r.stop_reason for r in a.learn.history] == [r.stop_reason for r in b.learn.history]
    assert len(a.learn.history) == 6 and a.learn.best_index == b.learn.best_index
    assert a.learn.learned_input_V.tobytes() == b.learn.learned_input_V.tobytes()


def test_loss_of_contact_is_named_not_divergence():
    """1 nN preload with 0.5 nN rms (2x, the rule is >= 5x) on the default soft sample."""
    from nbvs_ros.core.control.measurement import LossOfContactError, learn_input
    from nbvs_ros.core.control.miic import MIICConfig, MIICDivergedError
    from nbvs_ros.core.control.trajectory import band_limited_white_noise

    cfg = PlantConfig(seed=0)
    zd = band_limited_white_noise() - 2e-9  # 3 nN - 2 nN: preload 1 nN, rms 0.5 nN
    assert zd.mean() == pytest.approx(1e-9) and zd.std() == pytest.approx(0.5e-9)
    forces: dict = {}
    internal: dict = {}
    config = MIICConfig(max_iterations=6, target_e2_percent=0.0)
    with pytest.raises(LossOfContactError) as info:
        learn_input(_sim_play(cfg, forces, internal), zd, config)
    err = info.value
    assert not isinstance(err, MIICDivergedError)
    k = err.iteration
    f = forces[f"it{k:02d}"]
    n_lost = int(np.sum(f <= 0))  # recomputed from the force record
    assert k == 1 and n_lost > 0 and err.n_samples == n_lost
    assert err.min_force_N == f.min()
    assert str(err).startswith(
        f"loss of contact in iteration 1: {n_lost} samples with force <= 0 (min F = "
    )
    assert "raise the preload or lower the rms (preload >= 5x rms" in str(err)
    assert "2.00x rms" in str(err)
    # the plant's own (noise-free) contact force is 0 there: the tip was off the surface;
    # sensor noise puts about half of those samples at or below 0
    off = int(np.sum(internal["it01"] <= 0))
    assert 0.35 < n_lost / off < 0.65


def test_check_contact_counts_samples_at_or_below_zero():
    from nbvs_ros.core.control.measurement import LossOfContactError, check_contact

    zd = np.full(100, 3e-9) + 0.5e-9 * np.sin(np.arange(100))
    check_contact(zd, zd, 1)  # in contact: nothing
    f = zd.copy()
    f[[3, 50, 51]] = [0.0, -1e-12, -2e-12]
    with pytest.raises(LossOfContactError, match=r"iteration 4: 3 samples .*min F = -2e-12 N"):
        check_contact(f, zd, 4)
    # preload 3 nN = 8.5x rms (the rule holds) and the error grew: divergence is suspected
    from nbvs_ros.core.control.miic import MIICConfig, MIICLearner

    learner = MIICLearner(zd, MIICConfig(sample_rate_Hz=1000.0, cutoff_Hz=400.0))
    _, rep = learner.update(zd / 0.65e-9, zd * 1.001)  # AC-part E2 ~ 0.85 %
    with pytest.raises(LossOfContactError, match="suspect divergence") as info:
        check_contact(f, zd, 2, [rep])
    assert info.value.history == [rep]
    with pytest.raises(LossOfContactError) as info:
        check_contact(f, zd, 2)
    assert "divergence" not in str(info.value)
