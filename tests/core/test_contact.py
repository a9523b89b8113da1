"""Lee-Radok viscoelastic Hertz contact against analytical truths (Eq. 9-10)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from nbvs_ros.core.model.prony import PronySeries
from nbvs_ros.core.model.rig import TABLE_II_AVERAGE, Tip
from nbvs_ros.core.physics.contact import (
    hertz_force_N,
    lee_radok_h32_from_force,
    prony_step_coefficients,
    static_indentation_m,
)
from nbvs_ros.core.physics.hysteresis import HysteresisParams
from nbvs_ros.core.physics.plant import PlantConfig, PlantSimulator, simulate_run

FS = 50_000.0
PRONY = TABLE_II_AVERAGE
C1 = Tip().C1_per_sqrt_m
K = 0.065


def quiet(**kw) -> PlantConfig:
    return PlantConfig(noise_V_rms=0.0, **kw)


def test_C1_value() -> None:
    assert C1 == pytest.approx(3 * (1 - 0.25) / (4 * np.sqrt(57e-9)))


def test_step_coefficients_limits() -> None:
    a, b, A = prony_step_coefficients(PRONY, 1e-12)
    np.testing.assert_allclose(b, 1.0, rtol=1e-6)
    assert A == pytest.approx(PRONY.J_instantaneous_per_Pa, rel=1e-6)
    _, b, A = prony_step_coefficients(PRONY, 1e3)
    assert A == pytest.approx(PRONY.J0_per_Pa, rel=1e-4)


def test_ramp_and_hold_is_exact() -> None:
    dt, T, P0 = 1e-6, 40e-6, 3e-9
    n = 5000
    t = np.arange(n) * dt
    P = np.minimum(t / T, 1.0) * P0
    h32 = lee_radok_h32_from_force(P, dt, PRONY, C1)
    # closed form of C1 int J(t-s) dP(s) for a ramp of duration T then a hold
    J, tau = np.array(PRONY.J_per_Pa), np.array(PRONY.tau_s)

    def ramp_integral(tt: float) -> float:  # int_0^min(t,T) J(t - s) ds * P0 / T
        s1 = min(tt, T)
        memory = J * tau * (np.exp(-(tt - s1) / tau) - np.exp(-tt / tau))
        val = PRONY.J0_per_Pa * s1 + np.sum(memory)
        return val * P0 / T

    truth = C1 * np.array([ramp_integral(tt) for tt in t])
    np.testing.assert_allclose(h32, truth, rtol=1e-10, atol=1e-12 * truth.max())


def test_step_load_gives_creep_compliance() -> None:
    M, P0 = 8, 3e-9
    dt_sub = 1 / (FS * M)
    n = 50_000 * M // 10  # 0.1 s
    P = np.full(n, P0)
    P[0] = 0.0  # the step is a ramp over the first substep, centred at dt_sub / 2
    h32 = lee_radok_h32_from_force(P, dt_sub, PRONY, C1)[M::M]
    t = np.arange(1, h32.size + 1) / FS
    truth = C1 * PRONY.creep(t - dt_sub / 2) * P0
    np.testing.assert_allclose(h32, truth, rtol=1e-3)
    # long hold: fully relaxed Hertz, h^{3/2} = C1 J0 P
    P_long = np.full(200_000, P0)
    h_long = lee_radok_h32_from_force(P_long, 1e-5, PRONY, C1)
    assert h_long[-1] == pytest.approx(C1 * PRONY.J0_per_Pa * P0, rel=1e-12)


def test_plant_static_equilibrium_relaxed_hertz() -> None:
    u0 = 20.0
    plant = PlantSimulator(quiet(hysteresis=HysteresisParams.none()), "soft")
    blk = plant.process(np.full(40_000, u0), return_internals=True)  # 0.8 s = 32 tau_4
    P, h, z = blk.force_N[-1], blk.indentation_m[-1], blk.z_piezo_m[-1]
    assert z == pytest.approx(u0 * 10e-9, rel=1e-12)
    assert h**1.5 == pytest.approx(C1 * PRONY.J0_per_Pa * P, rel=1e-9)
    # independent solve of delta = P/k + h, h^{3/2} = C1 J0 P
    h_true = brentq(lambda x: x**1.5 - C1 * PRONY.J0_per_Pa * K * (z - x), 0, z, xtol=1e-22)
    assert h == pytest.approx(h_true, rel=1e-9)
    assert static_indentation_m(z, K, PRONY.J0_per_Pa, C1) == pytest.approx(h_true, rel=1e-9)
    assert blk.deflection_m[-1] + h == pytest.approx(z, rel=1e-14)


def test_elastic_limit_is_classic_hertz() -> None:
    E = 1.5e6
    elastic = PronySeries(J0_per_Pa=1 / E, J_per_Pa=(), tau_s=())
    plant = PlantSimulator(quiet(prony=elastic), "soft")
    rng = np.random.default_rng(5)
    u = 15.0 + np.cumsum(rng.normal(0, 0.2, 20_000))
    blk = plant.process(u, return_internals=True)
    h, P, d, z = blk.indentation_m, blk.force_N, blk.deflection_m, blk.z_piezo_m
    inc = P > 0
    assert inc.mean() > 0.9
    nu, R = 0.5, 57e-9
    P_hertz = 4 / 3 * E / (1 - nu**2) * np.sqrt(R) * h[inc] ** 1.5
    np.testing.assert_allclose(P[inc], P_hertz, rtol=1e-9)
    np.testing.assert_allclose(hertz_force_N(h[inc], E, Tip()), P_hertz, rtol=1e-12)
    np.testing.assert_allclose(d + h, np.maximum(z, 0.0), rtol=1e-12, atol=1e-20)


def test_hard_surface_deflection_is_base_travel_exactly() -> None:
    surf = 50e-9
    plant = PlantSimulator(quiet(surface_position_m=surf), "hard")
    u = 5.0 + 4.0 * np.sin(np.linspace(0, 60, 30_000))
    blk = plant.process(u, return_internals=True)
    np.testing.assert_array_equal(blk.deflection_m, np.maximum(blk.z_piezo_m - surf, 0.0))
    np.testing.assert_array_equal(blk.indentation_m, 0.0)
    np.testing.assert_array_equal(blk.force_N, K * blk.deflection_m)
    assert (blk.deflection_m == 0).any() and (blk.deflection_m > 0).any()


def test_retraction_loses_contact() -> None:
    plant = PlantSimulator(quiet(), "soft")
    u = np.concatenate([np.linspace(0, 20, 5000), np.full(5000, 20.0), np.full(20_000, -5.0)])
    blk = plant.process(u, return_internals=True)
    assert blk.force_N[9999] > 2e-9
    tail = slice(-10_000, None)
    np.testing.assert_array_equal(blk.force_N[tail], 0.0)
    np.testing.assert_array_equal(blk.indentation_m[tail], 0.0)


def lee_radok_periodic_truth(P: np.ndarray, fs: float) -> np.ndarray:
    """Periodic steady state: h^{3/2} = C1 irfft(jw J(jw) rfft(P)) (Eq. 8 rearranged)."""
    n = P.size
    w = 2 * np.pi * np.fft.rfftfreq(n, 1 / fs)
    return C1 * np.fft.irfft(PRONY.scaled_complex(w) * np.fft.rfft(P), n)


@pytest.mark.parametrize(("M", "bound"), [(8, 1e-3), (1, None)])
def test_periodic_run_matches_frequency_domain_truth(M: int, bound: float | None) -> None:
    n = 25_000  # 0.5 s, 2000 periods of 4 kHz
    k = np.arange(n)
    u = 20.0 + 3.0 * np.sin(2 * np.pi * 4000.0 * k / FS)
    run = simulate_run(quiet(oversampling=M), "soft", u, preroll_s=0.5)
    h32 = run.indentation_m**1.5
    truth = lee_radok_periodic_truth(run.force_N, FS)
    ac_err = np.std(h32 - truth) / np.std(truth)
    assert abs(np.mean(h32) / np.mean(truth) - 1) < 1e-6
    if bound is not None:
        assert ac_err < bound  # measured 1.5e-4 at 4 kHz (M = 1: 1.2e-2)
    else:
        assert ac_err > 5e-3  # M = 1: the piecewise-linear force assumption is visibly off


def test_broadband_run_matches_frequency_domain_truth() -> None:
    n = 50_000
    rng = np.random.default_rng(11)
    X = np.fft.rfft(rng.standard_normal(n))
    X[np.fft.rfftfreq(n, 1 / FS) > 4500.0] = 0
    X[0] = 0
    x = np.fft.irfft(X, n)
    u = 20.0 + 2.5 * x / x.std()
    run = simulate_run(quiet(), "soft", u, preroll_s=1.0)
    truth = lee_radok_periodic_truth(run.force_N, FS)
    assert np.std(run.indentation_m**1.5 - truth) / np.std(truth) < 1e-3
