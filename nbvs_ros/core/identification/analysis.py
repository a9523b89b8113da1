"""From force/indentation records to the creep compliance and moduli (paper Eq. 6-12).

``analyze_records`` takes P(t) (N) and h(t) (m); ``analyze_deflections`` takes the soft and
hard photodiode deflections (V) and the calibration (Eq. 6-7).  Both take the indenter
(:class:`~nbvs_ros.core.model.indenter.Indenter`: the paper's spherical tip, a cone or a flat
punch; a :class:`~nbvs_ros.core.model.rig.Tip` means the spherical tip), whose Lee-Radok exponent
m and contact constant C turn the records into jw J(jw) = F[h^m] / (C F[P]), and the option
groups of :mod:`nbvs_ros.core.identification.inputs` (``FitOptions``, ``SpectrumOptions``,
``StaticOptions``, ``CalibrationInputs``).  Both validate their inputs and raise
``AnalysisInputError`` with one line naming the problem and the fix; the result is an
:class:`~nbvs_ros.core.identification.result.AnalysisResult`.

The steps of ``analyze_records``: check the records and options, cap the Prony order at what
the band supports, place the static indentation (given, or self-consistent), take h^m, build
the spectrum, fit it (joint and paper methods), optionally condition J0 on the DC identity,
propagate the calibration errors and run the validity checks.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model.indenter import Indenter
from ..model.prony import creep_time_grid
from ..model.rig import Calibration, Tip
from .budget import UncertaintyBudget, propagate_calibration
from .compliance import (
    ComplianceSpectrum,
    NegativeIndentationError,
    compliance_spectrum,
    default_band,
    force_from_deflection,
    indentation_from_deflections,
    indentation_power,
)
from .dc_identity import DCCompliance, constrain_J0, dc_compliance
from .inputs import (
    MAX_ABS_VALUE,
    MIN_SAMPLES,
    AnalysisInputError,
    CalibrationInputs,
    FitOptions,
    SpectrumOptions,
    StaticOptions,
    check_contact,
    check_options,
    checked_indenter,
    checked_record,
    checked_records,
    grouped_options,
    make_calibration,
    make_indenter,
    make_tip,
)
from .prony_fit import PronyFit, fit_prony
from .result import AnalysisResult
from .static import StaticSolution, self_consistent_static
from .uncertainty import CalibrationUncertainty, indenter_calibration_sources
from .validity import AnalysisWarning, check_analysed_record, supported_order

#: The names callers import from here (the option groups and checks live in ``inputs``).
__all__ = [
    "MAX_ABS_VALUE",
    "MIN_SAMPLES",
    "AnalysisInputError",
    "AnalysisResult",
    "CalibrationInputs",
    "FitOptions",
    "SpectrumOptions",
    "StaticOptions",
    "analyze_deflections",
    "analyze_records",
    "grouped_options",
    "make_calibration",
    "make_indenter",
    "make_tip",
]


def analyze_records(
    force_N: ArrayLike,
    indentation_m: ArrayLike,
    sample_rate_Hz: float,
    tip: Indenter | Tip | None = None,
    *,
    fit: FitOptions | None = None,
    spectrum: SpectrumOptions | None = None,
    static: StaticOptions | None = None,
    calibration: CalibrationInputs | None = None,
) -> AnalysisResult:
    """Creep compliance from one period of force P(t) (N) and indentation h(t) (m).

    ``tip``: the indenter (:class:`~nbvs_ros.core.model.indenter.Indenter`, or a
    :class:`~nbvs_ros.core.model.rig.Tip` for the spherical tip; default the paper's tip): the
    spectrum is jw J(jw) = F[h^m] / (C F[P]) with its exponent m and constant C.  ``fit``,
    ``spectrum`` and ``static``: the options (defaults: BIC order, joint and paper fits,
    the band from 3 record bins to the trajectory's cutoff, absolute indentation).
    ``calibration``: the nominal K_t, C_t and the calibration stderrs (K_t, C_t, tip size, nu;
    None = unknown) propagated into ``AnalysisResult.budget``.

    Validity (:mod:`nbvs_ros.core.identification.validity`): the BIC search stops at
    ``supported_order(band)`` (one term per band decade plus one); an explicit larger
    ``order`` is fitted and flagged.  The result's ``warnings`` hold the coded findings; a
    constant force or indentation, samples beyond ``MAX_ABS_VALUE`` and the other bad inputs
    raise ``AnalysisInputError``.
    """
    fit, spectrum = fit or FitOptions(), spectrum or SpectrumOptions()
    static, calibration = static or StaticOptions(), calibration or CalibrationInputs()
    indenter = checked_indenter(tip)
    p, h = checked_records(force_N, indentation_m, sample_rate_Hz, spectrum.cutoff_Hz)
    fs = float(sample_rate_Hz)
    check_options(fit, static)
    check_contact(p, h)
    warnings: list[AnalysisWarning] = []
    fit = _capped_order(fit, p.size, fs, spectrum, warnings)
    h, static_sol = _static_indentation(p, h, fs, indenter, fit, spectrum, static, warnings)
    hm, n_clipped = _indentation_power(h, indenter, static.negative, warnings)
    spec = _spectrum(p, hm, fs, indenter, spectrum, warnings)
    joint, paper_fit = _fits(spec, fit)
    dc = dc_compliance(spec) if static.mode == "given" and not n_clipped else None
    joint, dc_constrained = _dc_constrained(joint, dc, fit.dc_constraint, warnings)
    chosen = joint if fit.method == "joint" else paper_fit
    assert chosen is not None  # the paper fit is computed whenever method == 'paper'
    s = chosen.series
    budget = _budget(chosen, joint, indenter, calibration, static_sol)
    warnings.extend(check_analysed_record(p, h, hm, indenter, spec, s, fs))
    t = creep_time_grid(s, fit.n_creep_points)
    return AnalysisResult(
        spectrum=spec,
        fit=chosen,
        joint_fit=joint,
        paper_fit=paper_fit,
        instantaneous_modulus_Pa=s.instantaneous_modulus_Pa,
        relaxed_modulus_Pa=s.relaxed_modulus_Pa,
        instantaneous_modulus_stderr_Pa=joint.instantaneous_modulus_stderr_Pa,
        relaxed_modulus_stderr_Pa=joint.relaxed_modulus_stderr_Pa,
        creep_time_s=t,
        creep_J_per_Pa=s.creep(t),
        static_offset_m=0.0 if static_sol is None else float(static_sol.offset_m),
        static=static_sol,
        indenter=indenter,
        sample_rate_Hz=fs,
        n_samples=int(p.size),
        cutoff_Hz=float(spectrum.cutoff_Hz),
        n_clipped=n_clipped,
        warnings=tuple(warnings),
        budget=budget,
        J0_dc_per_Pa=None if dc is None else dc.J0_per_Pa,
        J0_dc_stderr_per_Pa=None if dc is None else dc.stderr_per_Pa,
        dc_constrained=dc_constrained,
    )


def analyze_deflections(
    defl_soft_V: ArrayLike,
    defl_hard_V: ArrayLike,
    sample_rate_Hz: float,
    calibration: CalibrationInputs | None = None,
    tip: Indenter | Tip | None = None,
    *,
    fit: FitOptions | None = None,
    spectrum: SpectrumOptions | None = None,
    static: StaticOptions | None = None,
) -> AnalysisResult:
    """``analyze_records`` on F = K_t C_t d_S (Eq. 6) and Z_I = C_t (d_H - d_S) (Eq. 7).

    ``defl_soft_V`` / ``defl_hard_V``: photodiode deflections (V) on the soft sample and the
    hard reference under the same input, each referenced to its own contact point (otherwise
    pass ``StaticOptions('self_consistent')``).  ``calibration.calibration`` converts them
    (default :class:`~nbvs_ros.core.model.rig.Calibration`) and is the budget's nominal K_t,
    C_t.  The options as in ``analyze_records``.
    """
    inputs = calibration or CalibrationInputs()
    cal = inputs.calibration if inputs.calibration is not None else Calibration()
    ds = checked_record("soft deflection", defl_soft_V)
    dh = checked_record("hard deflection", defl_hard_V)
    if ds.size != dh.size:
        raise AnalysisInputError(
            f"soft deflection has {ds.size} samples but hard deflection has {dh.size}: "
            "both runs must use the same input and length"
        )
    F = force_from_deflection(ds, cal)
    Z = indentation_from_deflections(ds, dh, cal)
    return analyze_records(
        F,
        Z,
        sample_rate_Hz,
        tip,
        fit=fit,
        spectrum=spectrum,
        static=static,
        calibration=replace(inputs, calibration=cal),
    )


def _capped_order(
    fit: FitOptions,
    n_samples: int,
    sample_rate_Hz: float,
    spectrum: SpectrumOptions,
    warnings: list[AnalysisWarning],
) -> FitOptions:
    """``fit`` with the BIC search capped at the order the band supports.

    An explicit order above it is kept (live sessions ask for one) but flagged.
    """
    f_min = spectrum.f_min_Hz
    band_lo = f_min if f_min is not None else default_band(n_samples, sample_rate_Hz)[0]
    cutoff = float(spectrum.cutoff_Hz)
    n_supported = supported_order((float(band_lo), cutoff))
    if fit.order is not None and fit.order > n_supported:
        warnings.append(
            AnalysisWarning(
                "record_too_short",
                f"order {fit.order} exceeds the {n_supported} terms the band "
                f"{band_lo:.3g}-{cutoff:g} Hz ({np.log10(cutoff / band_lo):.2g} decades) "
                "supports (one per decade plus one): lower the order or record longer",
            )
        )
    return replace(fit, max_order=min(fit.max_order, n_supported))


def _fit_kwargs(fit: FitOptions) -> dict[str, Any]:
    return {"weighting": fit.weighting, "max_order": fit.max_order}


def _static_indentation(
    p: NDArray[np.float64],
    h: NDArray[np.float64],
    sample_rate_Hz: float,
    indenter: Indenter,
    fit: FitOptions,
    spectrum: SpectrumOptions,
    static: StaticOptions,
    warnings: list[AnalysisWarning],
) -> tuple[NDArray[np.float64], StaticSolution | None]:
    """The absolute indentation: ``h`` as given, or shifted by the self-consistent h0."""
    if static.mode != "self_consistent":
        return h, None

    def fit_J0(spec: ComplianceSpectrum) -> float:
        return fit_prony(spec, order=fit.order, **_fit_kwargs(fit)).series.J0_per_Pa

    try:
        sol = self_consistent_static(
            h,
            p,
            sample_rate_Hz,
            indenter.constant,
            fit_J0,
            exponent=indenter.exponent,
            spectrum_kwargs=spectrum.spectrum_kwargs(),
        )
    except ValueError as exc:
        raise AnalysisInputError(
            f"self-consistent static indentation failed: {exc}; "
            "check that force and indentation are in phase"
        ) from None
    if not sol.converged:
        warnings.append(
            AnalysisWarning(
                "static_not_converged", "self-consistent static indentation did not converge"
            )
        )
    return np.maximum(h + sol.offset_m, 0.0), sol


def _indentation_power(
    h: NDArray[np.float64], indenter: Indenter, negative: str, warnings: list[AnalysisWarning]
) -> tuple[NDArray[np.float64], int]:
    """h^m of the indenter and the number of negative samples clipped (``negative='clip'``)."""
    try:
        hm, n_clipped = indentation_power(h, indenter.exponent, negative=negative)
    except NegativeIndentationError as exc:
        raise AnalysisInputError(str(exc)) from None
    if n_clipped:
        warnings.append(
            AnalysisWarning(
                "indentation_clipped", f"{n_clipped} negative indentation samples clipped to 0"
            )
        )
    return hm, n_clipped


def _spectrum(
    p: NDArray[np.float64],
    hm: NDArray[np.float64],
    sample_rate_Hz: float,
    indenter: Indenter,
    spectrum: SpectrumOptions,
    warnings: list[AnalysisWarning],
) -> ComplianceSpectrum:
    try:
        spec = compliance_spectrum(
            p,
            hm,
            sample_rate_Hz,
            indenter.constant,
            exponent=indenter.exponent,
            **spectrum.spectrum_kwargs(),
        )
    except ValueError as exc:
        raise AnalysisInputError(f"{exc}: use a longer record or a wider band") from None
    if spec.n_spikes:
        warnings.append(
            AnalysisWarning(
                "spikes_downweighted",
                f"{spec.n_spikes} spectrum points flagged as spikes and down-weighted",
            )
        )
    return spec


def _fits(spectrum: ComplianceSpectrum, fit: FitOptions) -> tuple[PronyFit, PronyFit | None]:
    """The joint fit and, when asked for, the paper method's fit at the joint fit's order."""
    try:
        joint = fit_prony(spectrum, order=fit.order, method="joint", **_fit_kwargs(fit))
        paper_fit = (
            fit_prony(spectrum, order=joint.order, method="paper", **_fit_kwargs(fit))
            if (fit.paper or fit.method == "paper")
            else None
        )
    except ValueError as exc:
        raise AnalysisInputError(f"{exc}: lower the order or use a longer record") from None
    return joint, paper_fit


def _budget(
    fit: PronyFit,
    joint: PronyFit,
    indenter: Indenter,
    calibration: CalibrationInputs,
    static: StaticSolution | None,
) -> UncertaintyBudget:
    """Statistical plus calibration errors of ``fit`` (moduli stderrs of the joint fit)."""
    sources = indenter_calibration_sources(
        indenter, calibration.uncertainty or CalibrationUncertainty(), calibration.calibration
    )
    warn = (
        "self-consistent static indentation did not converge: the calibration scaling "
        "(every J by C_t^(m-1)/(C K_t), taus fixed) holds only at a converged fixed point",
    )
    return propagate_calibration(
        fit.series,
        fit.covariance,
        sources,
        instantaneous_modulus_stderr_Pa=joint.instantaneous_modulus_stderr_Pa,
        relaxed_modulus_stderr_Pa=joint.relaxed_modulus_stderr_Pa,
        warnings=warn if static is not None and not static.converged else (),
    )


def _dc_constrained(
    joint: PronyFit, dc: DCCompliance | None, wanted: bool, warnings: list[AnalysisWarning]
) -> tuple[PronyFit, bool]:
    """The joint fit conditioned on the DC identity's J0 when ``wanted`` and possible."""
    if not wanted:
        return joint, False
    if dc is None or joint.covariance is None:
        warnings.append(
            AnalysisWarning(
                "dc_constraint_not_applied",
                "DC constraint not applied: it needs absolute indentation without clipping",
            )
        )
        return joint, False
    try:
        cs, ccov = constrain_J0(joint.series, joint.covariance, dc.J0_per_Pa, dc.stderr_per_Pa)
    except ValueError as exc:
        warnings.append(AnalysisWarning("dc_constraint_not_applied", str(exc)))
        return joint, False
    return replace(joint, series=cs, covariance=ccov), True
