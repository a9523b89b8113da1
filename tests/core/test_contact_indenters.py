"""The plant's Lee-Radok contact for every indenter (m = 3/2, 2, 1) against independent truths.

Truths: the force-driven Lee-Radok recursion (``lee_radok_hm_from_force``, a different code path
from the displacement-driven plant solve), the closed-form step response C J(t) P0, brentq on
delta = P/k + h with h^m = C J0 P, the elastic closed forms, and the frequency-domain
periodic steady state.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from nbvs_ros.core.model.indenter import Indenter
from nbvs_ros.core.model.prony import PronySeries
from nbvs_ros.core.model.rig import TABLE_II_AVERAGE, Tip
from nbvs_ros.core.physics._kernels import contact_root
from nbvs_ros.core.physics.contact import (
    elastic_force_N,
    lee_radok_h32_from_force,
    lee_radok_hm_from_force,
    lee_radok_indentation_m,
    static_indentation_m,
)
from nbvs_ros.core.physics.hysteresis import HysteresisParams
from nbvs_ros.core.physics.plant import PlantConfig, PlantSimulator, simulate_run

FS = 50_000.0
K = 0.065
PRONY = TABLE_II_AVERAGE
INDENTERS = [Indenter.paraboloid(), Indenter.cone(70.0), Indenter.flat(100e-9)]
IDS = [i.kind for i in INDENTERS]


def quiet(**kw) -> PlantConfig:
    return PlantConfig(noise_V_rms=0.0, **kw)


def drive(n: int, seed: int = 3) -> np.ndarray:
    """A 0.1 s ramp to 20 V, then a random walk around it (always in contact)."""
    rng = np.random.default_rng(seed)
    ramp = np.linspace(0.0, 20.0, 5000)
    return np.r_[ramp, 20.0 + np.cumsum(rng.normal(0.0, 0.05, n - ramp.size))]


@pytest.mark.parametrize("c", [1e-3, 0.7, 45.0])
@pytest.mark.parametrize("e", [1e-20, 1e-9, 3.0])
@pytest.mark.parametrize("m", [1.0, 1.5, 2.0])
def test_contact_root_solves_h_to_the_m_plus_c_h_equals_e(m: float, c: float, e: float) -> None:
    h, _ = contact_root(m, c, e, 0.0)
    truth = brentq(lambda x: x**m + c * x - e, 0.0, max(e / c, e ** (1 / m)), xtol=1e-300)
    assert h == pytest.approx(truth, rel=1e-12)


@pytest.mark.parametrize("ind", INDENTERS, ids=IDS)
def test_plant_kernel_matches_force_driven_lee_radok(ind: Indenter) -> None:
    """M = 1: each output sample is one substep, so the plant's own (P, h) must satisfy the
    force-driven recursion h^m = C int J dP for P linear between samples, to rounding."""
    u = drive(30_000)
    blk = PlantSimulator(quiet(tip=ind, oversampling=1), "soft").process(u, return_internals=True)
    P, h = blk.force_N, blk.indentation_m
    assert np.all(P[6000:] > 0)  # always in contact after the ramp
    hm = lee_radok_hm_from_force(P, 1 / FS, PRONY, ind.constant)
    np.testing.assert_allclose(h**ind.exponent, hm, rtol=0, atol=1e-13 * hm.max())
    np.testing.assert_allclose(
        lee_radok_indentation_m(P, 1 / FS, PRONY, ind)[6000:], h[6000:], rtol=1e-11
    )
    np.testing.assert_allclose(blk.deflection_m + h, np.maximum(blk.z_piezo_m, 0.0), rtol=1e-12)


def test_force_driven_reference_of_the_sphere_is_unchanged() -> None:
    P = np.abs(np.random.default_rng(2).normal(3e-9, 5e-10, 2000))
    C1 = Tip().C1_per_sqrt_m
    np.testing.assert_array_equal(
        lee_radok_h32_from_force(P, 2e-5, PRONY, C1), lee_radok_hm_from_force(P, 2e-5, PRONY, C1)
    )


@pytest.mark.parametrize("ind", INDENTERS, ids=IDS)
def test_step_load_gives_creep_compliance(ind: Indenter) -> None:
    dt, P0 = 1 / (8 * FS), 3e-9
    P = np.full(50_000, P0)
    P[0] = 0.0  # a ramp over the first substep, centred at dt / 2
    t = np.arange(P.size) * dt
    h = lee_radok_indentation_m(P, dt, PRONY, ind)[8::8]
    truth = (ind.constant * PRONY.creep(t[8::8] - dt / 2) * P0) ** (1 / ind.exponent)
    np.testing.assert_allclose(h, truth, rtol=1e-3)


@pytest.mark.parametrize("ind", INDENTERS[1:], ids=IDS[1:])
def test_plant_static_equilibrium_relaxed(ind: Indenter) -> None:
    u0 = 20.0
    plant = PlantSimulator(quiet(tip=ind, hysteresis=HysteresisParams.none()), "soft")
    blk = plant.process(np.full(40_000, u0), return_internals=True)  # 0.8 s = 32 tau_4
    P, h, z = blk.force_N[-1], blk.indentation_m[-1], blk.z_piezo_m[-1]
    m, C, J0 = ind.exponent, ind.constant, PRONY.J0_per_Pa
    assert h**m == pytest.approx(C * J0 * P, rel=1e-9)
    h_true = brentq(lambda x: x**m - C * J0 * K * (z - x), 0, z, xtol=1e-22)
    assert h == pytest.approx(h_true, rel=1e-9)
    assert static_indentation_m(z, K, J0, C, m) == pytest.approx(h_true, rel=1e-9)


@pytest.mark.parametrize("ind", INDENTERS[1:], ids=IDS[1:])
def test_elastic_limit_is_the_closed_form(ind: Indenter) -> None:
    E = 1.5e6
    elastic = PronySeries(J0_per_Pa=1 / E, J_per_Pa=(), tau_s=())
    plant = PlantSimulator(quiet(tip=ind, prony=elastic), "soft")
    u = 15.0 + np.cumsum(np.random.default_rng(5).normal(0, 0.2, 20_000))
    blk = plant.process(u, return_internals=True)
    h, P = blk.indentation_m, blk.force_N
    inc = P > 0
    assert inc.mean() > 0.9
    nu = ind.poisson_ratio
    e_star = E / (1 - nu**2)
    if ind.kind == "cone":
        closed = 2 / np.pi * e_star * np.tan(np.radians(ind.half_angle_deg)) * h[inc] ** 2
    else:
        closed = 2 * ind.punch_radius_m * e_star * h[inc]
    np.testing.assert_allclose(P[inc], closed, rtol=1e-9)
    np.testing.assert_allclose(elastic_force_N(h[inc], E, ind), closed, rtol=1e-12)


@pytest.mark.parametrize("ind", INDENTERS[1:], ids=IDS[1:])
def test_broadband_run_matches_frequency_domain_truth(ind: Indenter) -> None:
    n = 50_000
    X = np.fft.rfft(np.random.default_rng(11).standard_normal(n))
    X[np.fft.rfftfreq(n, 1 / FS) > 4500.0] = 0
    X[0] = 0
    x = np.fft.irfft(X, n)
    run = simulate_run(quiet(tip=ind), "soft", 20.0 + 2.5 * x / x.std(), preroll_s=1.0)
    w = 2 * np.pi * np.fft.rfftfreq(n, 1 / FS)
    H = PRONY.scaled_complex(w)
    H[0] = PRONY.J0_per_Pa
    truth = ind.constant * np.fft.irfft(H * np.fft.rfft(run.force_N), n)
    hm = run.indentation_m**ind.exponent
    assert np.std(hm - truth) / np.std(truth) < 1e-3
    assert abs(np.mean(hm) / np.mean(truth) - 1) < 1e-6


def test_default_plant_is_the_paraboloid_bit_for_bit() -> None:
    u = drive(20_000)
    runs = [
        PlantSimulator(cfg, "soft").process(u, return_internals=True)
        for cfg in (
            PlantConfig(seed=4),
            PlantConfig(seed=4, tip=Tip()),
            PlantConfig(seed=4, tip=Indenter.paraboloid(57e-9, 0.5)),
        )
    ]
    assert PlantConfig(tip=Tip(80e-9, 0.3)).tip == Indenter.paraboloid(80e-9, 0.3)
    for other in runs[1:]:
        for name in ("photodiode_V", "force_N", "indentation_m", "deflection_m"):
            np.testing.assert_array_equal(getattr(other, name), getattr(runs[0], name))
