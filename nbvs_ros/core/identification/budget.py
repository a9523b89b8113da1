"""The uncertainty budget of a fitted Prony series: statistical plus calibration errors.

``propagate_calibration`` combines the fit's statistical covariance with the calibration
sources of :mod:`nbvs_ros.core.identification.uncertainty` (K_t, C_t, indenter size, nu) into an
:class:`UncertaintyBudget`.  Every J scales by the same factor s = C_t^(m-1) / (C K_t) and the
taus do not move, so the calibration covariance is var(ln s) g g^T with g = (J0, J_i, 0); the
derivation is in the docstring of :mod:`~nbvs_ros.core.identification.uncertainty`.
``compliance_scale`` is the exact s'/s for changed constants.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..model.prony import PronySeries
from .uncertainty import Source


def _q(a: float | None, b: float | None) -> float | None:
    """Quadrature sum, None if the statistical part is unknown."""
    return None if a is None else float(math.hypot(a, b or 0.0))


@dataclass(frozen=True)
class UncertaintyBudget:
    """Statistical, calibration and total standard errors of a fitted Prony series.

    ``relative_calibration_stderr``: sqrt(var(ln s)), the relative calibration stderr shared by
    J0, every J_i and both moduli (the taus have none).  Arrays are over (J0, J_1..J_n,
    tau_1..tau_n) in 1/Pa and s; moduli in Pa.  ``unknown``: sources left out (lower bound).
    """

    sources: tuple[Source, ...]
    relative_calibration_stderr: float
    parameters: NDArray[np.float64]
    statistical_stderr: NDArray[np.float64] | None
    calibration_stderr: NDArray[np.float64]
    total_stderr: NDArray[np.float64] | None
    total_covariance: NDArray[np.float64] | None
    instantaneous_modulus_Pa: float
    relaxed_modulus_Pa: float
    instantaneous_modulus_stderr_Pa: float | None
    relaxed_modulus_stderr_Pa: float | None
    warnings: tuple[str, ...] = ()

    @property
    def order(self) -> int:
        return (self.parameters.size - 1) // 2

    @property
    def unknown(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.sources if not s.known)

    @property
    def instantaneous_modulus_calibration_stderr_Pa(self) -> float:
        return self.instantaneous_modulus_Pa * self.relative_calibration_stderr

    @property
    def relaxed_modulus_calibration_stderr_Pa(self) -> float:
        return self.relaxed_modulus_Pa * self.relative_calibration_stderr

    @property
    def instantaneous_modulus_total_stderr_Pa(self) -> float | None:
        return _q(
            self.instantaneous_modulus_stderr_Pa, self.instantaneous_modulus_calibration_stderr_Pa
        )

    @property
    def relaxed_modulus_total_stderr_Pa(self) -> float | None:
        return _q(self.relaxed_modulus_stderr_Pa, self.relaxed_modulus_calibration_stderr_Pa)

    def split(self, a: NDArray[np.float64] | None) -> dict:
        """(J0, J, tau) parts of a parameter-length array (None stays None)."""
        n = self.order
        if a is None:
            return {"J0": None, "J": None, "tau": None}
        return {"J0": float(a[0]), "J": a[1 : n + 1].tolist(), "tau": a[n + 1 :].tolist()}

    def to_dict(self) -> dict:
        """JSON block ``uncertainty`` of ``nbvs analyze --json`` and results.json."""
        return {
            "relative_calibration_stderr": self.relative_calibration_stderr,
            "sources": [s.to_dict() for s in self.sources],
            "unknown_sources": list(self.unknown),
            "complete": not self.unknown,
            "statistical_stderr": self.split(self.statistical_stderr),
            "calibration_stderr": self.split(self.calibration_stderr),
            "total_stderr": self.split(self.total_stderr),
            "warnings": list(self.warnings),
        }


def propagate_calibration(
    series: PronySeries,
    covariance: NDArray[np.float64] | None,
    sources: Sequence[Source],
    *,
    instantaneous_modulus_stderr_Pa: float | None = None,
    relaxed_modulus_stderr_Pa: float | None = None,
    warnings: Sequence[str] = (),
) -> UncertaintyBudget:
    """Budget of ``series``: statistical (``covariance``) plus calibration (``sources``).

    Parameters
    ----------
    series : PronySeries
        The fitted series (1/Pa, s); its own stderrs are used when ``covariance`` is None.
    covariance : ndarray or None
        (2n + 1)^2 statistical covariance over (J0, J_i, tau_i).
    sources : sequence of Source
        Calibration sources (:func:`paraboloid_sources` etc.); unknown ones are skipped.
    instantaneous_modulus_stderr_Pa, relaxed_modulus_stderr_Pa : float or None
        Statistical stderrs of 1/J(0) and 1/J0 (Pa); derived from ``covariance`` when None.
    warnings : sequence of str
        Carried into the budget.

    Returns
    -------
    UncertaintyBudget
        Calibration covariance var(ln s) g g^T, g = (J0, J_i, 0): see the module docstring.
    """
    n = series.order
    theta = np.r_[series.J0_per_Pa, series.J_per_Pa, series.tau_s].astype(float)
    v = float(sum(s.rel_stderr**2 for s in sources))
    g = np.r_[theta[: n + 1], np.zeros(n)]
    cov_cal = v * np.outer(g, g)
    stat_sd: NDArray[np.float64] | None
    cov_tot: NDArray[np.float64] | None
    if covariance is not None:
        stat_sd = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
        cov_tot = covariance + cov_cal
    elif series.J0_stderr is not None and series.J_stderr is not None and series.tau_stderr:
        stat_sd = np.r_[series.J0_stderr, series.J_stderr, series.tau_stderr].astype(float)
        cov_tot = None
    else:
        stat_sd, cov_tot = None, None
    cal_sd = np.sqrt(np.diag(cov_cal))
    tot_sd = None if stat_sd is None else np.hypot(stat_sd, cal_sd)
    J_inst = series.J_instantaneous_per_Pa
    if covariance is not None:
        e = np.r_[np.ones(n + 1), np.zeros(n)]
        if instantaneous_modulus_stderr_Pa is None:
            instantaneous_modulus_stderr_Pa = float(
                np.sqrt(max(float(e @ covariance @ e), 0.0)) / J_inst**2
            )
        if relaxed_modulus_stderr_Pa is None:
            relaxed_modulus_stderr_Pa = float(
                np.sqrt(max(float(covariance[0, 0]), 0.0)) / series.J0_per_Pa**2
            )
    return UncertaintyBudget(
        sources=tuple(sources),
        relative_calibration_stderr=float(np.sqrt(v)),
        parameters=theta,
        statistical_stderr=stat_sd,
        calibration_stderr=cal_sd,
        total_stderr=tot_sd,
        total_covariance=cov_tot,
        instantaneous_modulus_Pa=1.0 / J_inst,
        relaxed_modulus_Pa=1.0 / series.J0_per_Pa,
        instantaneous_modulus_stderr_Pa=instantaneous_modulus_stderr_Pa,
        relaxed_modulus_stderr_Pa=relaxed_modulus_stderr_Pa,
        warnings=tuple(warnings),
    )


def compliance_scale(
    m: float, K_ratio: float = 1.0, Ct_ratio: float = 1.0, C_ratio: float = 1.0
) -> float:
    """Exact factor s'/s = Ct_ratio^(m-1) / (C_ratio K_ratio) on every J for changed constants.

    Both moduli change by the inverse: a paraboloid radius 10 % larger (C_ratio = 1/sqrt(1.1))
    gives s'/s = sqrt(1.1) and moduli times 1/sqrt(1.1), i.e. 4.65 % lower.
    """
    return float(Ct_ratio ** (m - 1.0) / (C_ratio * K_ratio))
