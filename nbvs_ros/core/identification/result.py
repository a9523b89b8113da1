"""What the analysis found: :class:`AnalysisResult` and its JSON layout (``nbvs analyze --json``).

Made by :func:`nbvs_ros.core.identification.analysis.analyze_records`; the spectrum, the Prony
fits, the moduli with their statistical and calibration standard errors, J(t) and the validity
warnings of one analysed soft/hard pair, with the derived rheology (E', E'', tan delta, E(t)).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model.indenter import Indenter
from ..model.prony import PronySeries
from ..model.rheology import (
    DynamicModuli,
    creep_compliance_stderr,
    dynamic_moduli,
    rheology_blocks,
    rheology_frequencies_Hz,
)
from .budget import UncertaintyBudget
from .compliance import ComplianceSpectrum
from .prony_fit import PronyFit
from .static import StaticSolution
from .validity import AnalysisWarning


@dataclass(frozen=True)
class AnalysisResult:
    """Everything ``analyze_records`` found.

    ``fit`` is the fit of the requested method; ``joint_fit`` and ``paper_fit`` are both kept
    (the paper fit uses the joint fit's order).  Moduli in Pa: instantaneous 1/J(0), relaxed
    1/J(inf) = 1/J0 (Eq. 10), with delta-method stderrs from the joint fit.  ``creep_time_s`` /
    ``creep_J_per_Pa``: J(t) of ``fit.series`` (Eq. 10).  ``static_offset_m``: h0 added to the
    indentation (0 when the indentation was given as absolute).  ``budget``: statistical,
    calibration and total standard errors of ``fit.series`` and both moduli
    (:mod:`nbvs_ros.core.identification.budget`).  ``J0_dc_per_Pa`` / ``J0_dc_stderr_per_Pa``:
    J0 from the DC identity mean(h^m) = C J0 mean(P) and its noise stderr (None with the
    self-consistent static indentation, which imposes that identity).  ``dc_constrained``: the
    joint fit was conditioned on that J0 (``FitOptions(dc_constraint=True)``).  ``indenter``:
    the contact geometry the records were analysed with (exponent m, constant C).
    """

    spectrum: ComplianceSpectrum
    fit: PronyFit
    joint_fit: PronyFit
    paper_fit: PronyFit | None
    instantaneous_modulus_Pa: float
    relaxed_modulus_Pa: float
    instantaneous_modulus_stderr_Pa: float | None
    relaxed_modulus_stderr_Pa: float | None
    creep_time_s: NDArray[np.float64]
    creep_J_per_Pa: NDArray[np.float64]
    static_offset_m: float
    static: StaticSolution | None
    indenter: Indenter
    sample_rate_Hz: float
    n_samples: int
    cutoff_Hz: float
    n_clipped: int
    warnings: tuple[AnalysisWarning, ...] = ()
    budget: UncertaintyBudget | None = None
    J0_dc_per_Pa: float | None = None
    J0_dc_stderr_per_Pa: float | None = None
    dc_constrained: bool = False
    extra: dict = field(default_factory=dict, compare=False)

    @property
    def series(self) -> PronySeries:
        return self.fit.series

    def _budget_dict(self) -> dict:
        """Calibration and total stderr keys (moduli and per Prony parameter)."""
        b = self.budget
        if b is None:
            return {}
        cal, tot = b.split(b.calibration_stderr), b.split(b.total_stderr)
        return {
            "instantaneous_modulus_calibration_stderr_Pa": (
                b.instantaneous_modulus_calibration_stderr_Pa
            ),
            "relaxed_modulus_calibration_stderr_Pa": b.relaxed_modulus_calibration_stderr_Pa,
            "instantaneous_modulus_total_stderr_Pa": b.instantaneous_modulus_total_stderr_Pa,
            "relaxed_modulus_total_stderr_Pa": b.relaxed_modulus_total_stderr_Pa,
            "prony_calibration_stderr": cal,
            "prony_total_stderr": tot,
            "uncertainty": b.to_dict(),
        }

    @property
    def covariance(self) -> NDArray[np.float64] | None:
        """Covariance of ``fit.series`` over (J0, J_i, tau_i) when it matches (None for 'paper')."""
        c = self.fit.covariance
        n = self.fit.series.order
        return c if c is not None and np.shape(c) == (2 * n + 1, 2 * n + 1) else None

    def rheology_frequencies_Hz(self, n_points: int = 40) -> NDArray[np.float64]:
        """Log-spaced frequencies (Hz) spanning the fitted band of the spectrum."""
        return rheology_frequencies_Hz(self.spectrum.freq_Hz, n_points)

    def dynamic_moduli(self, frequency_Hz: ArrayLike | None = None) -> DynamicModuli:
        """E', E'' (Pa) and tan(delta) of ``fit.series`` (:mod:`nbvs_ros.core.model.rheology`)."""
        f = self.rheology_frequencies_Hz() if frequency_Hz is None else frequency_Hz
        return dynamic_moduli(self.series, f, self.covariance)

    def rheology_blocks(self) -> dict:
        """``{"rheology": ..., "relaxation": ...}`` of :func:`core.model.rheology.rheology_blocks`:
        E', E'', tan(delta) over the band and E(t) on ``creep_time_s``, statistical stderrs
        from the fit's full covariance, the budget's common relative calibration error."""
        b = self.budget
        return rheology_blocks(
            self.series,
            self.rheology_frequencies_Hz(),
            self.creep_time_s,
            self.covariance,
            calibration_relative_stderr=None if b is None else b.relative_calibration_stderr,
        )

    def relaxation(self) -> dict | None:
        """E(t) on ``creep_time_s`` with stderr and its Prony form (None if not a solid)."""
        rel: dict | None = self.rheology_blocks()["relaxation"]
        return rel

    def creep_stderr_per_Pa(self) -> NDArray[np.float64] | None:
        """First-order stderr of J(t) on ``creep_time_s`` (1/Pa; None without covariance)."""
        cov = self.covariance
        return None if cov is None else creep_compliance_stderr(self.series, self.creep_time_s, cov)

    def rheology_dict(self) -> dict:
        """The ``rheology`` block of ``to_dict``: E', E'', tan(delta) and their stderr."""
        rh: dict = self.rheology_blocks()["rheology"]
        return rh

    @property
    def warning_messages(self) -> tuple[str, ...]:
        """The warnings as plain one-line messages (without codes)."""
        return tuple(w.message for w in self.warnings)

    @property
    def contact_constant(self) -> float:
        """The indenter's C of h^m = C int J dP (m^(m-2))."""
        return self.indenter.constant

    @property
    def C1_per_sqrt_m(self) -> float:
        """C1 (m^-1/2) of the spherical tip; ValueError for another indenter."""
        return self.indenter.C1_per_sqrt_m

    def to_dict(self) -> dict:
        """JSON-friendly summary (the ``nbvs analyze --json`` layout)."""
        prony = self.fit.series.to_dict()
        if self.budget is not None:
            b = self.budget
            cal, tot = b.split(b.calibration_stderr), b.split(b.total_stderr)
            prony.update(
                J0_calibration_stderr=cal["J0"],
                J_calibration_stderr=cal["J"],
                tau_calibration_stderr=cal["tau"],
                J0_total_stderr=tot["J0"],
                J_total_stderr=tot["J"],
                tau_total_stderr=tot["tau"],
            )
        out = {
            "order": self.fit.order,
            "method": self.fit.method,
            "prony": prony,
            "instantaneous_modulus_Pa": self.instantaneous_modulus_Pa,
            "relaxed_modulus_Pa": self.relaxed_modulus_Pa,
            "instantaneous_modulus_stderr_Pa": self.instantaneous_modulus_stderr_Pa,
            "relaxed_modulus_stderr_Pa": self.relaxed_modulus_stderr_Pa,
            **self._budget_dict(),
            "J0_dc_per_Pa": self.J0_dc_per_Pa,
            "J0_dc_stderr_per_Pa": self.J0_dc_stderr_per_Pa,
            "dc_constrained": self.dc_constrained,
            "joint": self.joint_fit.series.to_dict(),
            "criterion": self.joint_fit.criterion,
            "criterion_values": {str(k): v for k, v in self.joint_fit.criterion_values.items()},
            "rms_residual": self.fit.rms_residual,
            "relative_rms": self.fit.relative_rms,
            "spectrum": {
                "n_points": len(self.spectrum),
                "n_spikes": self.spectrum.n_spikes,
                "band_Hz": list(self.spectrum.band_Hz),
                "spike_freq_Hz": self.spectrum.freq_Hz[self.spectrum.spike].tolist(),
            },
            "static_offset_m": self.static_offset_m,
            "indenter": self.indenter.to_dict(),
            "sample_rate_Hz": self.sample_rate_Hz,
            "n_samples": self.n_samples,
            "cutoff_Hz": self.cutoff_Hz,
            "n_clipped": self.n_clipped,
            "warnings": [w.to_dict() for w in self.warnings],
            **self.rheology_blocks(),
        }
        if self.indenter.kind == "paraboloid":  # the key of the spherical tip, as before
            out["C1_per_sqrt_m"] = self.indenter.constant
        if self.paper_fit is not None:
            pf = self.paper_fit
            # fit_prony(method='paper') always sets the three columns
            assert pf.real is not None and pf.imag is not None and pf.average is not None
            out["paper"] = {
                "real": _nan_to_none(pf.real.to_dict()),
                "imag": _nan_to_none(pf.imag.to_dict()),
                "average": pf.average.to_dict(),
            }
        return out


def _nan_to_none(d: dict) -> dict:
    return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in d.items()}
