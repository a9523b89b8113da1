"""Rheology outputs from a fitted Prony creep-compliance series.

Conventions follow :mod:`nbvs_ros.core.model.prony` (paper Eq. 10-11): the creep compliance is
``J(t) = J0 + sum_i J_i exp(-t/tau_i)`` (1/Pa, t in s) and the frequency-scaled complex
compliance, in numpy's e^{-jwt} transform convention, is

    J*(w) = jw J(jw) = J0 + sum_i J_i jw tau_i / (1 + jw tau_i)        (1/Pa)

With this convention the complex modulus is

    E*(w) = 1 / J*(w) = E'(w) + j E''(w)                                (Pa)

so the storage modulus is ``E' = Re E*`` and the loss modulus ``E'' = Im E*``, which is
positive for a passive material (J_i < 0: Im J* < 0, hence Im E* > 0; a negative value flags
a non-passive fit and is reported as is, not folded); ``tan(delta) = E''/E'``.

Relaxation modulus (exact interconversion).  In Laplace terms s Jbar(s) = J*(s) and
s Ebar(s) = E*(s) = 1/J*(s), i.e. Ebar(s) Jbar(s) = 1/s^2 (the convolution identity
int_0^t E(t-u) dJ(u) = 1).  Writing J*(s) = N(s)/D(s) with D(s) = prod_i (1 + s tau_i),

    Ebar(s) = E*(s)/s = D(s) / (s N(s))

has simple poles at s = 0 (residue D(0)/N(0) = 1/J0) and at the n roots r_k of N (the poles
of 1/J*), with residues 1/(r_k dJ*/ds(r_k)).  Hence

    E(t) = E_inf + sum_k E_k exp(-t/rho_k),  E_inf = 1/J0,  rho_k = -1/r_k,
    E_k = 1/(r_k J*'(r_k)),  J*'(s) = sum_i J_i tau_i / (1 + s tau_i)^2,

with E(0) = E_inf + sum_k E_k = 1/J(0).  For a single term, rho = tau (J0 + J1)/J0.  The
roots are found as companion-matrix eigenvalues of N in the scaled variable s tau_ref
(tau_ref the geometric mean of the tau_i) and polished by Newton steps on J*(s) itself.

Standard errors are first-order (delta-method) propagations of the fit covariance over
(J0, J_1..J_n, tau_1..tau_n) (1/Pa, 1/Pa, s; see ``PronyFit.covariance``) through a
central-difference Jacobian.  They are statistical only.  The calibration part of the
uncertainty budget is a common relative error k on every J (taus fixed; see
:mod:`nbvs_ros.core.identification.uncertainty`), so it moves E', E'' and E(t) by the same relative
k
(E* = 1/J*) and leaves tan(delta) and the rho_k unchanged; the blocks carry k as
``calibration_relative_stderr`` instead of repeating it per point.

:func:`rheology_blocks` builds the ``rheology`` and ``relaxation`` JSON blocks; it is the one
builder for ``nbvs analyze --json`` (with the fit's full covariance) and for the session
summary of ``nbvs demo`` / ``nbvs measure`` (whose PronySeries message carries the parameter
stderrs but not their correlations, so it passes no covariance and the stderr arrays are
null there: a diagonal covariance overstated the stderrs of E', E'' and E(t) 1.2-50x in a
synthetic check).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import Polynomial
from numpy.typing import ArrayLike, NDArray

from nbvs_ros.core.model.prony import PronySeries, frequency_scaled_compliance


@dataclass(frozen=True)
class RelaxationSeries:
    """E(t) = E_inf + sum_k E_k exp(-t/rho_k) (Pa, s); ``rho_s`` ascending."""

    E_inf_Pa: float
    E_Pa: tuple[float, ...]
    rho_s: tuple[float, ...]

    @property
    def E_instantaneous_Pa(self) -> float:
        """E(0) = E_inf + sum E_k (Pa)."""
        return float(self.E_inf_Pa + sum(self.E_Pa))

    def modulus(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """E(t) (Pa) at times ``t_s`` >= 0 (s)."""
        t = np.asarray(t_s, dtype=float)
        Ek = np.asarray(self.E_Pa, dtype=float)
        rk = np.asarray(self.rho_s, dtype=float)
        if Ek.size == 0:
            return np.full(t.shape, self.E_inf_Pa)
        return self.E_inf_Pa + np.sum(Ek * np.exp(-t[..., None] / rk), axis=-1)

    def laplace(self, s: ArrayLike) -> NDArray[np.complex128]:
        """Ebar(s) = E_inf/s + sum E_k / (s + 1/rho_k) (Pa s)."""
        sv = np.asarray(s, dtype=complex)
        Ek = np.asarray(self.E_Pa, dtype=float)
        rk = np.asarray(self.rho_s, dtype=float)
        return self.E_inf_Pa / sv + np.sum(Ek / (sv[..., None] + 1.0 / rk), axis=-1)

    def to_dict(self) -> dict:
        return {"E_inf_Pa": self.E_inf_Pa, "E_Pa": list(self.E_Pa), "rho_s": list(self.rho_s)}


def complex_modulus(series: PronySeries, omega_rad_s: ArrayLike) -> NDArray[np.complex128]:
    """E*(w) = 1/J*(w) (Pa) at angular frequencies ``omega_rad_s`` (rad/s)."""
    return 1.0 / series.scaled_complex(omega_rad_s)


def _params(series: PronySeries) -> NDArray[np.float64]:
    return np.r_[series.J0_per_Pa, np.asarray(series.J_per_Pa), np.asarray(series.tau_s)]


def _series(p: NDArray[np.float64], n: int) -> PronySeries:
    return PronySeries(
        J0_per_Pa=float(p[0]),
        J_per_Pa=tuple(float(v) for v in p[1 : n + 1]),
        tau_s=tuple(float(v) for v in p[n + 1 :]),
    )


def _moduli(p: NDArray[np.float64], n: int, w: NDArray[np.float64]) -> NDArray[np.float64]:
    E = 1.0 / frequency_scaled_compliance(w, p[0], p[1 : n + 1], p[n + 1 :])
    return np.concatenate([E.real, E.imag, E.imag / E.real])


def relaxation_series(series: PronySeries) -> RelaxationSeries:
    """Exact interconversion of the Prony creep compliance to a relaxation-modulus series.

    Parameters
    ----------
    series : PronySeries
        J(t) = J0 + sum J_i exp(-t/tau_i); needs J0 != 0 and J(0) != 0.

    Returns
    -------
    RelaxationSeries
        E_inf = 1/J0 (Pa), E_k (Pa), rho_k = -1/r_k (s) with r_k the roots of the compliance
        numerator N(s) (see the module docstring).  Raises ``ValueError`` when a root is not
        real and negative (no real decaying relaxation series: not a passive solid).
    """
    J0 = float(series.J0_per_Pa)
    Ji = np.asarray(series.J_per_Pa, dtype=float)
    tau = np.asarray(series.tau_s, dtype=float)
    n = tau.size
    if not np.isfinite(J0) or J0 == 0.0 or series.J_instantaneous_per_Pa == 0.0:
        raise ValueError("relaxation modulus needs finite, non-zero J0 and J(0)")
    if n == 0:
        return RelaxationSeries(E_inf_Pa=1.0 / J0, E_Pa=(), rho_s=())
    tref = float(np.exp(np.mean(np.log(tau))))
    a = tau / tref  # scaled variable u = s tref
    D = Polynomial([1.0])
    for ak in a:
        D = D * Polynomial([1.0, ak])
    N = J0 * D
    for i in range(n):
        term = Polynomial([0.0, Ji[i] * a[i]])
        for k in range(n):
            if k != i:
                term = term * Polynomial([1.0, a[k]])
        N = N + term
    u = N.roots()
    s: NDArray[np.complex128] = np.asarray(u, dtype=np.complex128) * (1.0 / tref)

    def f(sv: NDArray[np.complex128]) -> NDArray[np.complex128]:
        return J0 + np.sum(Ji * sv[:, None] * tau / (1.0 + sv[:, None] * tau), axis=1)

    def df(sv: NDArray[np.complex128]) -> NDArray[np.complex128]:
        return np.sum(Ji * tau / (1.0 + sv[:, None] * tau) ** 2, axis=1)

    for _ in range(8):  # Newton polish on J*(s) (well conditioned near each simple root)
        step = f(s) / df(s)
        s = s - step
        if np.all(np.abs(step) <= 1e-15 * np.abs(s)):
            break
    if np.any(np.abs(s.imag) > 1e-8 * np.abs(s)) or np.any(s.real >= 0):
        raise ValueError(
            f"compliance numerator has roots {s} that are not real and negative: "
            "no decaying relaxation series"
        )
    r = s.real
    Ek = 1.0 / (r * df(r.astype(complex)).real)
    rho = -1.0 / r
    order = np.argsort(rho)
    return RelaxationSeries(
        E_inf_Pa=1.0 / J0,
        E_Pa=tuple(float(v) for v in Ek[order]),
        rho_s=tuple(float(v) for v in rho[order]),
    )


def relaxation_modulus(series: PronySeries, t_s: ArrayLike) -> NDArray[np.float64]:
    """E(t) (Pa) at ``t_s`` (s) from the exact interconversion of ``series``."""
    return relaxation_series(series).modulus(t_s)


def propagate(
    fun: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    p: NDArray[np.float64],
    covariance: NDArray[np.float64],
    rel_step: float = 1e-6,
) -> NDArray[np.float64]:
    """First-order stderr sqrt(diag(G C G^T)) of ``fun`` at ``p`` with a central-difference G."""
    p = np.asarray(p, dtype=float)
    f0 = np.asarray(fun(p), dtype=float)
    G = np.empty((f0.size, p.size))
    for k in range(p.size):
        h = rel_step * max(abs(p[k]), 1e-300)
        pp, pm = p.copy(), p.copy()
        pp[k] += h
        pm[k] -= h
        G[:, k] = (np.asarray(fun(pp)) - np.asarray(fun(pm))) / (2.0 * h)
    var = np.einsum("ij,jk,ik->i", G, covariance, G)
    return np.sqrt(np.clip(var, 0.0, None))


def _check_cov(series: PronySeries, covariance: NDArray[np.float64] | None) -> bool:
    n = series.order
    return covariance is not None and np.shape(covariance) == (2 * n + 1, 2 * n + 1)


@dataclass(frozen=True)
class DynamicModuli:
    """E'(f), E''(f) (Pa) and tan(delta) at ``frequency_Hz``, with stderr (None without cov)."""

    frequency_Hz: NDArray[np.float64]
    storage_Pa: NDArray[np.float64]
    loss_Pa: NDArray[np.float64]
    tan_delta: NDArray[np.float64]
    storage_stderr_Pa: NDArray[np.float64] | None = None
    loss_stderr_Pa: NDArray[np.float64] | None = None
    tan_delta_stderr: NDArray[np.float64] | None = None


def dynamic_moduli(
    series: PronySeries,
    frequency_Hz: ArrayLike,
    covariance: NDArray[np.float64] | None = None,
) -> DynamicModuli:
    """Storage/loss moduli and loss tangent at ``frequency_Hz`` (Hz; w = 2 pi f).

    E' = Re(1/J*), E'' = Im(1/J*) (> 0 for a passive material), tan(delta) = E''/E'.
    ``covariance`` over (J0, J_i, tau_i) (1/Pa, 1/Pa, s) gives first-order standard errors.
    """
    f = np.asarray(frequency_Hz, dtype=float).ravel()
    w = 2.0 * np.pi * f
    n = series.order
    p = _params(series)
    v = _moduli(p, n, w)
    m = f.size
    se: list[NDArray[np.float64] | None] = [None, None, None]
    if _check_cov(series, covariance):
        assert covariance is not None
        s = propagate(lambda q: _moduli(q, n, w), p, covariance)
        se = [s[:m], s[m : 2 * m], s[2 * m :]]
    return DynamicModuli(f, v[:m], v[m : 2 * m], v[2 * m :], se[0], se[1], se[2])


def relaxation_modulus_stderr(
    series: PronySeries, t_s: ArrayLike, covariance: NDArray[np.float64]
) -> NDArray[np.float64]:
    """First-order stderr of E(t) (Pa) at ``t_s`` (s) from the (J0, J_i, tau_i) covariance."""
    t = np.asarray(t_s, dtype=float).ravel()
    n = series.order
    return propagate(
        lambda q: relaxation_series(_series(q, n)).modulus(t), _params(series), covariance
    )


def creep_compliance_stderr(
    series: PronySeries, t_s: ArrayLike, covariance: NDArray[np.float64]
) -> NDArray[np.float64]:
    """First-order stderr of J(t) (1/Pa) at ``t_s`` (s) from the (J0, J_i, tau_i) covariance."""
    t = np.asarray(t_s, dtype=float).ravel()
    n = series.order
    return propagate(lambda q: _series(q, n).creep(t), _params(series), covariance)


#: ``stderr_basis`` of the blocks: what the ``*_stderr*`` arrays are.
STDERR_BASIS = {
    "fit_covariance": "statistical (noise) standard errors: first-order propagation of the "
    "fit's full covariance over (J0, J_i, tau_i); calibration not included, see "
    "calibration_relative_stderr",
    "unavailable": "no standard errors: the parameter correlations are not available here (the "
    "PronySeries message carries per-parameter stderrs only); `nbvs analyze BAG --json` "
    "gives them from the full covariance",
}


def rheology_frequencies_Hz(freq_Hz: ArrayLike, n_points: int = 40) -> NDArray[np.float64]:
    """``n_points`` log-spaced frequencies (Hz) spanning the positive ``freq_Hz`` (the band)."""
    f = np.asarray(freq_Hz, dtype=float)
    f = f[np.isfinite(f) & (f > 0)]
    if f.size == 0:
        raise ValueError("no positive frequencies to span")
    return np.geomspace(float(f.min()), float(f.max()), n_points)


def _lst(a: NDArray[np.float64] | None) -> list | None:
    return None if a is None else [float(v) for v in np.asarray(a, dtype=float).ravel()]


def rheology_blocks(
    series: PronySeries,
    frequency_Hz: ArrayLike,
    time_s: ArrayLike,
    covariance: NDArray[np.float64] | None = None,
    *,
    calibration_relative_stderr: float | None = None,
) -> dict:
    """The ``rheology`` and ``relaxation`` JSON blocks of a Prony creep series.

    Parameters
    ----------
    series : PronySeries
        J(t) = J0 + sum J_i exp(-t/tau_i) (1/Pa, s).
    frequency_Hz : array_like
        Frequencies (Hz) of E'(f), E''(f), tan(delta)(f) (E* = 1/J*(2 pi f)).
    time_s : array_like
        Times (s) of E(t) (exact interconversion, :func:`relaxation_series`).
    covariance : ndarray or None
        (2n+1) x (2n+1) covariance over (J0, J_i, tau_i); None (or a wrong shape): the
        ``*_stderr*`` entries are None and ``stderr_basis`` is ``'unavailable'``.
    calibration_relative_stderr : float or None
        Common relative calibration error k of every J (the budget's); copied into both
        blocks: E', E'', E(t) carry the same relative error k, tan(delta) none.

    Returns
    -------
    dict
        ``{"rheology": {frequency_Hz, storage_modulus_Pa, loss_modulus_Pa, tan_delta,
        storage_modulus_stderr_Pa, loss_modulus_stderr_Pa, tan_delta_stderr, stderr_basis,
        stderr_note, calibration_relative_stderr}, "relaxation": {time_s, modulus_Pa,
        modulus_stderr_Pa, prony: {E_inf_Pa, E_Pa, rho_s}, stderr_basis, stderr_note,
        calibration_relative_stderr} or None}``; ``relaxation`` is None when the series has
        no decaying relaxation form (not a passive solid).
    """
    cov = covariance if _check_cov(series, covariance) else None
    basis = "fit_covariance" if cov is not None else "unavailable"
    k = calibration_relative_stderr
    k = None if k is None or not np.isfinite(k) else float(k)
    common: dict[str, str | float | None] = {
        "stderr_basis": basis,
        "stderr_note": STDERR_BASIS[basis],
        "calibration_relative_stderr": k,
    }
    dm = dynamic_moduli(series, frequency_Hz, cov)
    rheology = {
        "frequency_Hz": _lst(dm.frequency_Hz),
        "storage_modulus_Pa": _lst(dm.storage_Pa),
        "loss_modulus_Pa": _lst(dm.loss_Pa),
        "tan_delta": _lst(dm.tan_delta),
        "storage_modulus_stderr_Pa": _lst(dm.storage_stderr_Pa),
        "loss_modulus_stderr_Pa": _lst(dm.loss_stderr_Pa),
        "tan_delta_stderr": _lst(dm.tan_delta_stderr),
        **common,
    }
    try:
        rel = relaxation_series(series)
    except ValueError:
        return {"rheology": rheology, "relaxation": None}
    t = np.asarray(time_s, dtype=float).ravel()
    se = relaxation_modulus_stderr(series, t, cov) if cov is not None else None
    relaxation = {
        "time_s": _lst(t),
        "modulus_Pa": _lst(rel.modulus(t)),
        "modulus_stderr_Pa": _lst(se),
        "prony": rel.to_dict(),
        **common,
    }
    return {"rheology": rheology, "relaxation": relaxation}
