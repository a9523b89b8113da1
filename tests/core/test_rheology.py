"""Rheology outputs (core/model/rheology.py) against independent closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from nbvs_ros.core.model.prony import PronySeries
from nbvs_ros.core.model.rheology import (
    dynamic_moduli,
    relaxation_modulus_stderr,
    relaxation_series,
)
from nbvs_ros.core.model.rig import TABLE_II_AVERAGE


def _jstar_s(series: PronySeries, s: np.ndarray) -> np.ndarray:
    """J*(s) = J0 + sum J_i s tau_i/(1 + s tau_i) at real or complex s (independent of core)."""
    out = np.full(s.shape, series.J0_per_Pa, dtype=complex)
    for Ji, ti in zip(series.J_per_Pa, series.tau_s, strict=True):
        out += Ji * s * ti / (1.0 + s * ti)
    return out


def test_one_term_solid_closed_forms() -> None:
    J0, J1, tau = 2.0e-5, -1.2e-5, 3.0e-3
    series = PronySeries(J0_per_Pa=J0, J_per_Pa=(J1,), tau_s=(tau,))
    f = np.logspace(0, 5, 31)
    w = 2 * np.pi * f
    Estar = 1.0 / (J0 + J1 * 1j * w * tau / (1 + 1j * w * tau))
    dm = dynamic_moduli(series, f)
    np.testing.assert_allclose(dm.storage_Pa, Estar.real, rtol=1e-12)
    np.testing.assert_allclose(dm.loss_Pa, Estar.imag, rtol=1e-12)
    assert np.all(dm.loss_Pa > 0)
    np.testing.assert_allclose(dm.tan_delta, Estar.imag / Estar.real, rtol=1e-12)
    # E(t) = E_inf + (E0 - E_inf) exp(-t/rho), rho = tau (J0 + J1)/J0
    E_inf, E0, rho = 1 / J0, 1 / (J0 + J1), tau * (J0 + J1) / J0
    rel = relaxation_series(series)
    assert rel.rho_s[0] == pytest.approx(rho, rel=1e-12)
    assert rel.E_inf_Pa == pytest.approx(E_inf, rel=1e-12)
    t = np.linspace(0, 0.05, 101)
    np.testing.assert_allclose(rel.modulus(t), E_inf + (E0 - E_inf) * np.exp(-t / rho), rtol=1e-12)


def test_table_ii_interconversion() -> None:
    S = TABLE_II_AVERAGE
    rel = relaxation_series(S)
    assert rel.E_instantaneous_Pa == pytest.approx(1 / S.J_instantaneous_per_Pa, rel=1e-9)
    assert rel.modulus(np.array([1e3]))[0] == pytest.approx(1 / S.J0_per_Pa, rel=1e-9)
    assert all(r > 0 for r in rel.rho_s) and all(e > 0 for e in rel.E_Pa)
    # Laplace form: s Ebar(s) J*(s) = 1 at real and complex s
    for s in (np.array([3.0, 1e2, 1e3, 1e4, 1e5, 1e6]), 1j * np.logspace(0, 6, 7) + 50.0):
        np.testing.assert_allclose(s * rel.laplace(s) * _jstar_s(S, s), 1.0, rtol=1e-9)
    # convolution identity int_0^t E(t-u) dJ(u) = 1 (with the jump J(0) at u = 0)
    T, M = 0.05, 400_001
    u = np.linspace(0, T, M)
    dJdu = sum(-Ji / ti * np.exp(-u / ti) for Ji, ti in zip(S.J_per_Pa, S.tau_s, strict=True))
    for t in (1e-4, 3e-3, 0.05):
        uu = u[u <= t]
        integrand = rel.modulus(t - uu) * dJdu[: uu.size]
        val = rel.modulus(np.array([t]))[0] * S.J_instantaneous_per_Pa + np.trapezoid(integrand, uu)
        assert val == pytest.approx(1.0, abs=1e-5)


def test_table_ii_moduli_direct() -> None:
    S = TABLE_II_AVERAGE
    f = np.logspace(0, 4, 41)
    s = 2j * np.pi * f
    E = 1.0 / _jstar_s(S, s)
    dm = dynamic_moduli(S, f)
    np.testing.assert_allclose(dm.storage_Pa, E.real, rtol=1e-12)
    np.testing.assert_allclose(dm.loss_Pa, E.imag, rtol=1e-12)
    np.testing.assert_allclose(dm.tan_delta, E.imag / E.real, rtol=1e-12)
    assert dm.storage_stderr_Pa is None


def test_stderr_against_monte_carlo() -> None:
    S = TABLE_II_AVERAGE
    n = S.order
    p = np.r_[S.J0_per_Pa, S.J_per_Pa, S.tau_s]
    sd = 0.01 * np.abs(p)
    rng = np.random.default_rng(12)
    A = rng.normal(size=(p.size, p.size))
    corr = np.corrcoef(A @ A.T + 3 * np.eye(p.size))
    C = corr * np.outer(sd, sd)
    f = np.logspace(0, 4, 9)
    t = np.logspace(-5, -1, 9)
    dm = dynamic_moduli(S, f, C)
    se_E = relaxation_modulus_stderr(S, t, C)
    draws = rng.multivariate_normal(p, C, size=4000)
    sp, lo, td, Et = [], [], [], []
    for q in draws:
        Sq = PronySeries(J0_per_Pa=q[0], J_per_Pa=tuple(q[1 : n + 1]), tau_s=tuple(q[n + 1 :]))
        d = dynamic_moduli(Sq, f)
        sp.append(d.storage_Pa)
        lo.append(d.loss_Pa)
        td.append(d.tan_delta)
        Et.append(relaxation_series(Sq).modulus(t))
    assert dm.storage_stderr_Pa is not None and dm.loss_stderr_Pa is not None
    assert dm.tan_delta_stderr is not None
    np.testing.assert_allclose(dm.storage_stderr_Pa, np.std(sp, axis=0), rtol=0.2)
    np.testing.assert_allclose(dm.loss_stderr_Pa, np.std(lo, axis=0), rtol=0.2)
    np.testing.assert_allclose(dm.tan_delta_stderr, np.std(td, axis=0), rtol=0.2)
    np.testing.assert_allclose(se_E, np.std(Et, axis=0), rtol=0.2)


def test_non_passive_refused() -> None:
    with pytest.raises(ValueError):
        relaxation_series(PronySeries(J0_per_Pa=0.0, J_per_Pa=(1e-6,), tau_s=(1e-3,)))


@pytest.mark.parametrize("n", [2, 3, 5, 6])
def test_interconversion_robust_up_to_order_six(n: int) -> None:
    tau = tuple(np.geomspace(1e-6, 1.0, n))
    J = tuple(-1e-6 * (1 + 0.3 * k) for k in range(n))
    S = PronySeries(J0_per_Pa=1.5 * sum(-x for x in J) + 1e-6, J_per_Pa=J, tau_s=tau)
    rel = relaxation_series(S)
    assert len(rel.rho_s) == n and all(r > 0 for r in rel.rho_s)
    assert rel.E_instantaneous_Pa == pytest.approx(1 / S.J_instantaneous_per_Pa, rel=1e-9)
    s = np.geomspace(1e-2, 1e8, 23)
    np.testing.assert_allclose(s * rel.laplace(s) * _jstar_s(S, s), 1.0, rtol=1e-9)
