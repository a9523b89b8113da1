"""Prony-series fit of the frequency-scaled complex compliance (paper Eq. 10-12).

Model (Eq. 11 times jw, numpy's e^{-jwt} convention)::

    jw J(jw) = J0 + sum_i J_i jw tau_i / (1 + jw tau_i)
    Re = J0 + sum J_i w^2 tau_i^2 / (1 + w^2 tau_i^2),   Im = sum J_i w tau_i / (1 + w^2 tau_i^2)

which is Eq. 12 multiplied by jw.  Methods:

* ``'joint'`` (default): Re and Im rows in one weighted least-squares problem (weights: see
  ``fit_prony``; by default inverse variance with an adaptive model-error floor).  Nonlinear
  parameters are log(tau_i), bounded to [1/(2 pi f_max)/10, 10/(2 pi f_min)]; the amplitudes
  J0, J_i enter linearly and are eliminated by linear least squares inside the residual
  (variable projection, Kaufman's Jacobian); several log-spaced starts plus a warm start from
  the order below; ``scipy.optimize.least_squares`` (trf).  Standard errors from the Jacobian
  in the full parameter set (J0, J_i, log tau_i): cov = s^2 (J^T J)^-1, s^2 = RSS/(N - p), tau
  stderr in seconds by the delta method (tau * stderr(log tau)).
* ``'paper'``: the paper's procedure (MATLAB nlinfit): Re and Im fitted separately with the
  same model and weights, then J_i and tau_i averaged (taus matched in ascending order);
  J0 only from the Re fit ("NA" for Im).  Returns the three columns of Table II.

When the data come from ``ComplianceSpectrum`` the model is averaged over the rfft bins of each
group with the group's |X|^2 weights (exact, via the stored frequency moments), so the fit has
no binning bias.  Order selection (``order=None``): BIC (Schwarz) with a Gaussian likelihood of
unknown scale, N ln(RSS/N) + p ln N, p = 2n + 1, N = number of real residuals, over n = 1..6;
BIC is used rather than AIC because it does not over-fit the many, very precise points.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model.prony import PronySeries
from .multistart import best_run, problem_key
from .prony_weights import FitData, FitInputs, fit_inputs, model_error_floor

if TYPE_CHECKING:  # pragma: no cover
    from .compliance import ComplianceSpectrum

METHODS = ("joint", "paper")
#: Highest Prony order a fit accepts.
MAX_ORDER = 12
WEIGHTINGS = ("auto", "adaptive", "inverse_variance", "relative", "uniform")


@dataclass(frozen=True)
class PronyFit:
    """Result of ``fit_prony``.

    ``series``: the fitted PronySeries (taus ascending) with standard errors; for 'paper' this
    is the average column.  ``covariance``: over (J0, J_1..J_n, tau_1..tau_n) in 1/Pa and s
    (None for 'paper').  ``rms_residual``: sqrt(RSS/N) of the weighted residuals (about 1 with
    inverse-variance weights and an adequate model); ``relative_rms``: rms of
    |model - data| / |data| over the points.  ``criterion_values``: BIC per order tried.
    ``real``/``imag``/``average``: the paper method's three columns (None for 'joint').
    """

    series: PronySeries
    method: str
    order: int
    rms_residual: float
    relative_rms: float
    criterion: str
    criterion_values: dict[int, float]
    covariance: NDArray[np.float64] | None
    n_points: int
    cost: float
    success: bool
    real: PronySeries | None = None
    imag: PronySeries | None = None
    average: PronySeries | None = None
    extra: dict = field(default_factory=dict, compare=False)

    @property
    def instantaneous_modulus_stderr_Pa(self) -> float | None:
        """Delta-method stderr of 1/J(0) (Pa) from ``covariance`` (None without it)."""
        if self.covariance is None:
            return None
        n = self.order
        g = np.zeros(2 * n + 1)
        g[: n + 1] = 1.0
        var = float(g @ self.covariance @ g)
        return float(np.sqrt(max(var, 0.0)) / self.series.J_instantaneous_per_Pa**2)

    @property
    def relaxed_modulus_stderr_Pa(self) -> float | None:
        """Delta-method stderr of 1/J0 (Pa) from ``covariance`` (None without it)."""
        if self.covariance is None:
            return None
        var = float(self.covariance[0, 0])
        return float(np.sqrt(max(var, 0.0)) / self.series.J0_per_Pa**2)


# --------------------------------------------------------------------------- data and model


def _averaged_basis(
    data: FitData, tau: NDArray[np.float64]
) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """Group-averaged phi_i = jw tau_i/(1 + jw tau_i) and d phi_i / d log tau_i, shape (G, n)."""
    jwt = 1j * data.omega[:, None] * tau[None, :]
    D = 1.0 + jwt
    inv: NDArray[np.complex128] = np.zeros_like(jwt)
    dinv: NDArray[np.complex128] = np.zeros_like(jwt)
    mjt = -1j * tau[None, :]
    r = jwt / D
    term = 1.0 / D  # m = 0
    M = data.moments.shape[1]
    for m in range(M):
        if m > 0:
            term = term * mjt / D
        t = data.moments[:, m][:, None] * term
        inv += t
        dinv += t * (m - (m + 1) * r)
    return 1.0 - inv, -dinv


class _Problem:
    """Variable-projection least squares for one part set ('both', 're' or 'im')."""

    def __init__(self, data: FitData, parts: str, with_J0: bool) -> None:
        self.d = data
        self.parts = parts
        self.with_J0 = with_J0
        self.sre = np.sqrt(data.w_re)
        self.sim = np.sqrt(data.w_im)
        rows = []
        if parts in ("both", "re"):
            rows.append(self.sre * data.y.real)
        if parts in ("both", "im"):
            rows.append(self.sim * data.y.imag)
        self.b = np.concatenate(rows)
        self._cache_x: NDArray | None = None

    def _stack(self, Z: NDArray[np.complex128]) -> NDArray[np.float64]:
        rows = []
        if self.parts in ("both", "re"):
            rows.append(self.sre[:, None] * Z.real)
        if self.parts in ("both", "im"):
            rows.append(self.sim[:, None] * Z.imag)
        return np.concatenate(rows, axis=0)

    def design(self, logtau: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        phi, dphi = _averaged_basis(self.d, np.exp(logtau))
        A = self._stack(phi)
        if self.with_J0:
            A = np.concatenate([self._stack(np.ones((phi.shape[0], 1), complex)), A], axis=1)
        return A, self._stack(dphi)

    def _solve(self, x: NDArray[np.float64]) -> None:
        if self._cache_x is not None and np.array_equal(x, self._cache_x):
            return
        A, dA = self.design(x)
        Q, R = np.linalg.qr(A)
        try:
            c = np.linalg.solve(R, Q.T @ self.b)
        except np.linalg.LinAlgError:
            c = np.linalg.lstsq(A, self.b, rcond=None)[0]
        if not np.all(np.isfinite(c)):
            c = np.linalg.lstsq(A, self.b, rcond=None)[0]
        self._cache_x = x.copy()
        self._A, self._dA, self._Q, self._c = A, dA, Q, c
        self._r = A @ c - self.b

    def residual(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        self._solve(x)
        return self._r

    def jac(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        self._solve(x)
        off = 1 if self.with_J0 else 0
        V = self._dA * self._c[off:][None, :]
        return V - self._Q @ (self._Q.T @ V)

    def amplitudes(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        self._solve(x)
        return self._c.copy()

    def full_jacobian(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """d residual / d (amplitudes..., log tau...)."""
        self._solve(x)
        off = 1 if self.with_J0 else 0
        return np.concatenate([self._A, self._dA * self._c[off:][None, :]], axis=1)


@dataclass
class _OrderFit:
    logtau: NDArray[np.float64]
    amps: NDArray[np.float64]
    cost: float
    rss: float
    success: bool
    cov_full: NDArray[np.float64]  # over (amps..., log tau...)
    n_rows: int


def _starts(n: int, lo: float, hi: float, warm: NDArray | None) -> list[NDArray[np.float64]]:
    """Log-spaced initial log-tau sets inside (lo, hi), plus a warm start."""
    starts = []
    seg = (hi - lo) / n
    for shift, shrink in ((0.5, 1.0), (0.2, 1.0), (0.8, 1.0), (0.5, 0.6), (0.5, 0.3)):
        mid = 0.5 * (lo + hi)
        pos = lo + seg * (np.arange(n, dtype=np.float64) + shift)
        starts.append(mid + shrink * (pos - mid))
    if warm is not None and warm.size == n - 1:
        pts = np.sort(np.r_[lo, warm, hi])
        gap = int(np.argmax(np.diff(pts)))
        starts.insert(0, np.sort(np.r_[warm, 0.5 * (pts[gap] + pts[gap + 1])]))
    elif warm is not None and warm.size == n:
        starts.insert(0, np.sort(warm))
    return starts


def _fit_order(
    data: FitData,
    n: int,
    parts: str,
    with_J0: bool,
    bounds: tuple[float, float],
    warm: NDArray | None,
    n_starts: int,
) -> _OrderFit:
    prob = _Problem(data, parts, with_J0)
    lo, hi = bounds
    band_lo = -float(np.log(data.omega.max()))  # log tau at the band's corners
    band_hi = -float(np.log(data.omega.min()))
    band_lo, band_hi = max(band_lo, lo), min(band_hi, hi)
    eps = 1e-9 * (hi - lo)
    starts = [np.clip(x0, lo + eps, hi - eps) for x0 in _starts(n, band_lo, band_hi, warm)]
    d = data  # everything the residual depends on: a repeated run is looked up, not rerun
    key = problem_key(d.omega, d.moments, d.y, d.w_re, d.w_im, parts, with_J0, lo, hi)
    best = best_run(prob.residual, prob.jac, starts[: max(1, n_starts)], bounds, key)
    if best is None:
        raise RuntimeError(f"Prony fit of order {n} failed from every start")
    x = best.x
    Jf = prob.full_jacobian(x)
    r = prob.residual(x)
    rss = float(r @ r)
    n_rows = r.size
    p = Jf.shape[1]
    s2 = rss / max(n_rows - p, 1)
    cov = s2 * _inv_normal(Jf)
    return _OrderFit(
        x.copy(), prob.amplitudes(x), float(best.cost), rss, bool(best.success), cov, n_rows
    )


def _inv_normal(Jf: NDArray[np.float64]) -> NDArray[np.float64]:
    """(J^T J)^-1 via the SVD of the column-equilibrated Jacobian (columns differ by ~1e6)."""
    norms = np.linalg.norm(Jf, axis=0)
    norms[norms == 0] = 1.0
    _, sv, Vt = np.linalg.svd(Jf / norms, full_matrices=False)
    inv_s2 = np.where(sv > 1e-13 * sv[0], 1.0 / sv**2, 0.0)
    return (Vt.T * inv_s2) @ Vt / np.outer(norms, norms)


def _bic(rss: float, n_rows: int, p: int, scale: float) -> float:
    return float(n_rows * np.log(max(rss, 1e-300 * scale) / n_rows) + p * np.log(n_rows))


def _series_from(of: _OrderFit, with_J0: bool) -> tuple[PronySeries, NDArray[np.float64]]:
    """PronySeries (taus ascending) and the covariance over (J0, J_i, tau_i) in SI units."""
    n = of.logtau.size
    order = np.argsort(of.logtau)
    tau = np.exp(of.logtau[order])
    off = 1 if with_J0 else 0
    Ji = of.amps[off:][order]
    # reorder covariance: (J0?, J_i..., logtau_i...)
    idx = ([0] if with_J0 else []) + [off + i for i in order] + [off + n + i for i in order]
    C = of.cov_full[np.ix_(idx, idx)]
    T = np.diag(np.r_[np.ones(off + n), tau])  # delta method for tau = exp(log tau)
    C = T @ C @ T
    sd = np.sqrt(np.clip(np.diag(C), 0.0, None))
    series = PronySeries(
        J0_per_Pa=float(of.amps[0]) if with_J0 else float("nan"),
        J_per_Pa=tuple(float(v) for v in Ji),
        tau_s=tuple(float(v) for v in tau),
        J0_stderr=float(sd[0]) if with_J0 else None,
        J_stderr=tuple(float(v) for v in sd[off : off + n]),
        tau_stderr=tuple(float(v) for v in sd[off + n :]),
    )
    return series, C


def _model(data: FitData, of: _OrderFit) -> NDArray[np.complex128]:
    phi, _ = _averaged_basis(data, np.exp(of.logtau))
    return of.amps[0] + phi @ of.amps[1:]


def _series_model(data: FitData, series: PronySeries) -> NDArray[np.complex128]:
    """Group-averaged jw J(jw) of ``series`` at the data points."""
    phi, _ = _averaged_basis(data, np.asarray(series.tau_s, dtype=float))
    return series.J0_per_Pa + phi @ np.asarray(series.J_per_Pa, dtype=float)


def _log_tau_bounds(
    inp: FitInputs, tau_bounds_s: tuple[float, float] | None
) -> tuple[float, float]:
    """log tau bounds: given, or [1/(2 pi f_max)/10, 10/(2 pi f_min)] of the points."""
    if tau_bounds_s is None:
        f_min, f_max = float(inp.f.min()), float(inp.f.max())
        tau_bounds_s = (1.0 / (2 * np.pi * f_max) / 10.0, 10.0 / (2 * np.pi * f_min))
    bounds = (float(np.log(tau_bounds_s[0])), float(np.log(tau_bounds_s[1])))
    if not bounds[0] < bounds[1]:
        raise ValueError(f"tau bounds must be increasing, got {tau_bounds_s}")
    return bounds


def _orders(order: int | None, max_order: int, n_points: int) -> list[int]:
    """The orders to fit: ``order`` alone, or 1..max_order (p = 2n + 1 < N = 2 n_points)."""
    G = n_points
    if order is not None:
        if not 1 <= order <= MAX_ORDER:
            raise ValueError(f"order must be in 1..{MAX_ORDER}, got {order}")
        if 2 * order + 1 >= 2 * G:
            raise ValueError(f"order {order} needs more than {G} spectrum points")
        return [order]
    orders = list(range(1, min(max_order, (2 * G - 2) // 2) + 1))
    if not orders:
        raise ValueError(f"too few spectrum points ({G}) for a Prony fit")
    return orders


def _weighted(
    inp: FitInputs, mode: str, orders: list[int], bounds: tuple[float, float], n_starts: int
) -> tuple[FitData, float, NDArray[np.float64] | None]:
    """The weighted points of ``mode``, the model-error floor eps^2 and a warm start.

    'adaptive': a relative-weight fit at the highest order, then inverse-variance weights with
    the floor eps^2 |y|^2 estimated from its residuals (twice); its taus are the warm start.
    """
    if mode == "adaptive":
        n_ref = orders[-1]
        data = inp.relative()
        of = _fit_order(data, n_ref, "both", True, bounds, None, n_starts)
        eps2 = 0.0
        for _ in range(2):
            eps2 = model_error_floor(inp, _model(data, of) - inp.y, 2 * n_ref + 1)
            data = inp.floored(eps2)
            of = _fit_order(data, n_ref, "both", True, bounds, of.logtau, n_starts)
        return data, eps2, of.logtau
    if mode == "inverse_variance":
        if inp.var is None:
            raise ValueError("inverse_variance weighting needs weights or a ComplianceSpectrum")
        return inp.floored(0.0), 0.0, None
    if mode == "relative":
        return inp.relative(), 0.0, None
    return inp.data(inp.factor / np.median(inp.factor)), 0.0, None


def fit_prony(
    spectrum: ComplianceSpectrum | None = None,
    *,
    freq_Hz: ArrayLike | None = None,
    value: ArrayLike | None = None,
    weight: ArrayLike | None = None,
    order: int | None = None,
    method: str = "joint",
    weighting: str = "auto",
    max_order: int = 6,
    n_starts: int = 6,
    tau_bounds_s: tuple[float, float] | None = None,
) -> PronyFit:
    """Fit jw J(jw) (1/Pa) with an order-n Prony series (Eq. 10-12).

    Give either a ``ComplianceSpectrum`` (exact group-averaged model, its weights) or plain
    arrays ``freq_Hz`` (Hz), ``value`` (complex, 1/Pa) and optional ``weight`` (per point, for
    each of Re and Im).  ``weighting``: 'auto' ('adaptive' when variances are available, else
    'relative'); 'adaptive': weights 2/(variance + eps^2 |value|^2) with the relative
    model-error floor eps fitted to the residuals of a relative-weight fit (Paule-Mandel:
    chi^2 = N - p; eps = 0, i.e. pure inverse variance, when the data agree with the model
    within their noise, so the fit reaches the Cramer-Rao bound, while residual resonances or
    other model errors cannot make the most precise points dominate); 'inverse_variance'
    (eps = 0 always); 'relative' (1/|value|^2) or 'uniform'.  The spike down-weighting of a
    spectrum is kept in all of them.  ``order=None`` selects n in 1..``max_order`` by BIC.
    ``tau_bounds_s`` defaults to [1/(2 pi f_max)/10, 10/(2 pi f_min)].
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if weighting not in WEIGHTINGS:
        raise ValueError(f"weighting must be one of {WEIGHTINGS}, got {weighting!r}")
    inp = fit_inputs(spectrum, freq_Hz, value, weight)
    bounds = _log_tau_bounds(inp, tau_bounds_s)
    orders = _orders(order, max_order, inp.y.size)
    mode = weighting
    if mode == "auto":
        mode = "adaptive" if inp.var is not None else "relative"
    data, eps2, warm = _weighted(inp, mode, orders, bounds, n_starts)
    if order is None:
        warm = None  # the BIC search warm-starts each order from the one below
    G = inp.y.size
    scale = float(np.sum(data.w_re * np.abs(data.y) ** 2))

    fits: dict[int, _OrderFit] = {}
    crit: dict[int, float] = {}
    for n in orders:
        of = _fit_order(data, n, "both", True, bounds, warm, n_starts)
        fits[n] = of
        crit[n] = _bic(of.rss, of.n_rows, 2 * n + 1, scale)
        warm = of.logtau
    n_best = min(crit, key=crit.__getitem__) if order is None else order
    of = fits[n_best]
    series, C = _series_from(of, True)
    model = _series_model(data, series)
    rel = float(np.sqrt(np.mean(np.abs(model - data.y) ** 2 / np.abs(data.y) ** 2)))
    info = {"weighting": mode, "model_error_rel": float(np.sqrt(eps2))}
    if method == "joint":
        return PronyFit(
            series=series,
            method="joint",
            order=n_best,
            rms_residual=float(np.sqrt(of.rss / of.n_rows)),
            relative_rms=rel,
            covariance=C,
            cost=of.cost,
            success=of.success,
            extra=info,
            criterion="bic",
            criterion_values=crit,
            n_points=G,
        )

    return _paper_fit(data, of, bounds, n_starts, crit, info)


def _paper_fit(
    data: FitData,
    of: _OrderFit,
    bounds: tuple[float, float],
    n_starts: int,
    crit: dict[int, float],
    info: dict,
) -> PronyFit:
    """The paper's method at the joint fit's order: Re and Im apart, then averaged (Table II)."""
    n_best, G = of.logtau.size, data.y.size
    fre = _fit_order(data, n_best, "re", True, bounds, of.logtau, n_starts)
    fim = _fit_order(data, n_best, "im", False, bounds, of.logtau, n_starts)
    s_re, _ = _series_from(fre, True)
    s_im, _ = _series_from(fim, False)
    J = 0.5 * (np.array(s_re.J_per_Pa) + np.array(s_im.J_per_Pa))
    tau = 0.5 * (np.array(s_re.tau_s) + np.array(s_im.tau_s))
    J_sd = 0.5 * np.hypot(np.array(s_re.J_stderr), np.array(s_im.J_stderr))
    t_sd = 0.5 * np.hypot(np.array(s_re.tau_stderr), np.array(s_im.tau_stderr))
    order_idx = np.argsort(tau)
    avg = PronySeries(
        J0_per_Pa=s_re.J0_per_Pa,
        J_per_Pa=tuple(float(J[i]) for i in order_idx),
        tau_s=tuple(float(tau[i]) for i in order_idx),
        J0_stderr=s_re.J0_stderr,
        J_stderr=tuple(float(J_sd[i]) for i in order_idx),
        tau_stderr=tuple(float(t_sd[i]) for i in order_idx),
    )
    model = _series_model(data, avg)
    r_avg = np.r_[
        np.sqrt(data.w_re) * (model - data.y).real, np.sqrt(data.w_im) * (model - data.y).imag
    ]
    rel = float(np.sqrt(np.mean(np.abs(model - data.y) ** 2 / np.abs(data.y) ** 2)))
    return PronyFit(
        series=avg,
        method="paper",
        order=n_best,
        rms_residual=float(np.sqrt(np.mean(r_avg**2))),
        relative_rms=rel,
        covariance=None,
        cost=0.5 * float(r_avg @ r_avg),
        success=fre.success and fim.success,
        real=s_re,
        imag=s_im,
        average=avg,
        extra={
            "rms_real": float(np.sqrt(fre.rss / fre.n_rows)),
            "rms_imag": float(np.sqrt(fim.rss / fim.n_rows)),
            **info,
        },
        criterion="bic",
        criterion_values=crit,
        n_points=G,
    )
