"""From force/indentation records to the creep compliance and moduli (paper Eq. 6-12).

``analyze_records`` takes P(t) (N) and h(t) (m); ``analyze_deflections`` takes the soft and
hard photodiode deflections (V) and the calibration (Eq. 6-7).  Both take the indenter
(:class:`~nbvs_ros.core.model.indenter.Indenter`: the paper's spherical tip, a cone or a flat
punch; a :class:`~nbvs_ros.core.model.rig.Tip` means the spherical tip), whose Lee-Radok exponent
m and contact constant C turn the records into jw J(jw) = F[h^m] / (C F[P]).  Both validate
their inputs and raise ``AnalysisInputError`` with one line naming the problem and the fix.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TypedDict

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...errors import NbvsError
from ..model.indenter import Indenter
from ..model.prony import PronySeries, creep_time_grid
from ..model.rheology import (
    DynamicModuli,
    creep_compliance_stderr,
    dynamic_moduli,
    rheology_blocks,
    rheology_frequencies_Hz,
)
from ..model.rig import Calibration, Sampling, Tip, as_indenter
from .compliance import (
    ComplianceSpectrum,
    NegativeIndentationError,
    StaticSolution,
    compliance_spectrum,
    default_band,
    force_from_deflection,
    indentation_from_deflections,
    indentation_power,
    self_consistent_static,
)
from .prony_fit import METHODS, WEIGHTINGS, PronyFit, fit_prony
from .uncertainty import (
    CalibrationUncertainty,
    UncertaintyBudget,
    constrain_J0,
    dc_compliance,
    indenter_calibration_sources,
    propagate_calibration,
)
from .validity import (
    AnalysisWarning,
    check_hertz_large_indentation,
    check_loss_of_contact,
    check_low_coherence,
    check_moduli,
    check_nonlinear_excitation,
    check_record_length,
    check_units,
    constant_input_problem,
    supported_order,
)

#: Fewest samples accepted for one record.
MIN_SAMPLES = 256
#: The band must span at least this many decades (from 3 record bins up to the cutoff).
MIN_BAND_DECADES = 1.0
STATIC_MODES = ("given", "self_consistent")
#: Plausible AFM tip radii (m): 1 nm (sharpest tips) to 100 um (colloidal probes).
TIP_RADIUS_RANGE_M = (1e-9, 1e-4)
#: Larger |sample| values are refused (their squares and h^{3/2} would overflow).
MAX_ABS_VALUE = 1e30
#: Record timing defaults; the single source is :mod:`nbvs_ros.core.model.rig`.
_SAMPLING = Sampling()


class AnalysisInputError(NbvsError, ValueError):
    """Bad analysis input; the message is one line naming the problem and the fix."""


@dataclass(frozen=True)
class AnalysisResult:
    """Everything ``analyze_records`` found.

    ``fit`` is the fit of the requested method; ``joint_fit`` and ``paper_fit`` are both kept
    (the paper fit uses the joint fit's order).  Moduli in Pa: instantaneous 1/J(0), relaxed
    1/J(inf) = 1/J0 (Eq. 10), with delta-method stderrs from the joint fit.  ``creep_time_s`` /
    ``creep_J_per_Pa``: J(t) of ``fit.series`` (Eq. 10).  ``static_offset_m``: h0 added to the
    indentation (0 when the indentation was given as absolute).  ``budget``: statistical,
    calibration and total standard errors of ``fit.series`` and both moduli
    (:mod:`nbvs_ros.core.identification.uncertainty`).  ``J0_dc_per_Pa`` / ``J0_dc_stderr_per_Pa``:
    J0 from
    the DC identity mean(h^{3/2}) = C1 J0 mean(P) and its noise stderr (None with the
    self-consistent static indentation, which imposes that identity).  ``dc_constrained``: the
    joint fit was conditioned on that J0 (``dc_constraint=True``).
    ``indenter``: the contact
    geometry the records were analysed with (exponent m, constant C).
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


# --------------------------------------------------------------------------- validation


def make_tip(radius_m: float, poisson_ratio: float) -> Tip:
    """``Tip`` with ``AnalysisInputError`` instead of ValueError for bad constants.

    The radius must lie in ``TIP_RADIUS_RANGE_M`` (1 nm to 100 um: sharp tips to colloidal
    probes); a radius outside it is almost always a unit slip (e.g. 1 for 1 um, or inf).
    """
    lo, hi = TIP_RADIUS_RANGE_M
    r = float(radius_m)
    if not lo <= r <= hi:
        raise AnalysisInputError(
            f"tip radius {r:g} m is outside the AFM range {lo:g}-{hi:g} m: pass the radius in "
            "metres (e.g. 57e-9 for 57 nm)"
        )
    try:
        return Tip(radius_m=r, poisson_ratio=float(poisson_ratio))
    except ValueError as exc:
        raise AnalysisInputError(
            f"{exc}: pass a positive tip radius in metres "
            "(e.g. 57e-9) and a Poisson ratio in (-1, 0.5]"
        ) from None


def make_indenter(
    kind: str | None = None,
    *,
    radius_m: float | None = None,
    half_angle_deg: float | None = None,
    punch_radius_m: float | None = None,
    poisson_ratio: float | None = None,
    base: Indenter | Tip | None = None,
    names: dict[str, str] | None = None,
) -> Indenter:
    """:meth:`Indenter.from_args` with ``AnalysisInputError`` instead of ValueError.

    ``None`` keeps the value of ``base`` (default the paper's spherical tip); ``names`` maps
    field names to the caller's spelling (CLI flags) in the message.
    """
    lo, hi = TIP_RADIUS_RANGE_M
    for value, what in ((radius_m, "tip radius"), (punch_radius_m, "punch radius")):
        # Outside 1 nm - 100 um a radius is almost always a unit slip (1 for 1 um, or inf).
        if value is not None and not lo <= float(value) <= hi:
            raise AnalysisInputError(
                f"{what} {float(value):g} m is outside the AFM range {lo:g}-{hi:g} m: pass "
                "the radius in metres (e.g. 57e-9 for 57 nm)"
            )
    try:
        return Indenter.from_args(
            kind,
            radius_m=radius_m,
            half_angle_deg=half_angle_deg,
            punch_radius_m=punch_radius_m,
            poisson_ratio=poisson_ratio,
            base=as_indenter(base),
            names=names,
        )
    except ValueError as exc:
        raise AnalysisInputError(str(exc)) from None


def make_calibration(spring_constant_N_per_m: float, sensitivity_m_per_V: float) -> Calibration:
    """``Calibration`` with ``AnalysisInputError`` instead of ValueError for bad constants."""
    try:
        return Calibration(float(spring_constant_N_per_m), float(sensitivity_m_per_V))
    except ValueError as exc:
        raise AnalysisInputError(
            f"{exc}: pass the calibrated cantilever constants (e.g. 0.065 N/m and 85e-9 m/V)"
        ) from None


def _record(name: str, x: ArrayLike) -> NDArray[np.float64]:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise AnalysisInputError(f"{name} is not numeric: pass an array of numbers") from None
    if a.ndim != 1:
        raise AnalysisInputError(
            f"{name} must be a 1-D record, got shape {a.shape}: pass one channel as a flat array"
        )
    bad = ~np.isfinite(a)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise AnalysisInputError(
            f"{name} has {int(bad.sum())} non-finite samples (first at index {i}, value {a[i]}): "
            "remove or interpolate them before the analysis"
        )
    big = np.abs(a) > MAX_ABS_VALUE
    if big.any():
        i = int(np.flatnonzero(big)[0])
        raise AnalysisInputError(
            f"{name} has {int(big.sum())} samples beyond {MAX_ABS_VALUE:g} (first at index {i}, "
            f"value {a[i]:g}): not a physical value; check the units (SI: N, m, V)"
        )
    return a


def _check_common(n: int, sample_rate_Hz: float, cutoff_Hz: float) -> None:
    if not (np.isfinite(sample_rate_Hz) and sample_rate_Hz > 0):
        raise AnalysisInputError(
            f"sample rate must be a positive number of Hz, got "
            f"{sample_rate_Hz}: pass the record's sampling rate"
        )
    nyq = sample_rate_Hz / 2.0
    if not (np.isfinite(cutoff_Hz) and cutoff_Hz > 0):
        raise AnalysisInputError(
            f"cutoff must be a positive frequency, got {cutoff_Hz} Hz: "
            "pass the trajectory's cutoff (e.g. 4500)"
        )
    if cutoff_Hz >= nyq:
        raise AnalysisInputError(
            f"cutoff {cutoff_Hz:g} Hz is not below the Nyquist frequency {nyq:g} Hz: "
            "lower the cutoff or record at a higher sample rate"
        )
    if n < MIN_SAMPLES:
        raise AnalysisInputError(
            f"record has only {n} samples: at least {MIN_SAMPLES} are needed "
            "(record one full period of the excitation)"
        )
    f_lo, _ = default_band(n, sample_rate_Hz, cutoff_Hz)
    if np.log10(cutoff_Hz / f_lo) < MIN_BAND_DECADES:
        need = 3.0 * 10**MIN_BAND_DECADES / cutoff_Hz
        raise AnalysisInputError(
            f"record of {n / sample_rate_Hz:.3g} s is too short for the band up to "
            f"{cutoff_Hz:g} Hz: record at least {need:.3g} s or raise the cutoff"
        )


# --------------------------------------------------------------------------- analysis


class _SpectrumKwargs(TypedDict):
    """Keyword options of :func:`compliance_spectrum` that the analysis sets."""

    f_min_Hz: float | None
    f_max_Hz: float
    bins_per_decade: float
    spike_k: float
    spike_rel_floor: float


class _FitKwargs(TypedDict):
    """Keyword options of :func:`fit_prony` that the analysis sets."""

    weighting: str
    max_order: int


def analyze_records(
    force_N: ArrayLike,
    indentation_m: ArrayLike,
    sample_rate_Hz: float,
    tip: Indenter | Tip | None = None,
    *,
    order: int | None = None,
    method: str = "joint",
    cutoff_Hz: float = _SAMPLING.cutoff_Hz,
    f_min_Hz: float | None = None,
    bins_per_decade: float = 20.0,
    weighting: str = "auto",
    static: str = "given",
    negative: str = "raise",
    paper: bool = True,
    max_order: int = 6,
    spike_k: float = 5.0,
    spike_rel_floor: float = 0.01,
    n_creep_points: int = 200,
    calibration: Calibration | None = None,
    uncertainty: CalibrationUncertainty | None = None,
    dc_constraint: bool = False,
) -> AnalysisResult:
    """Creep compliance from one period of force P(t) (N) and indentation h(t) (m).

    ``tip``: the indenter (:class:`~nbvs_ros.core.model.indenter.Indenter`, or a
    :class:`~nbvs_ros.core.model.rig.Tip` for the spherical tip; default the paper's tip): the
    spectrum is jw J(jw) = F[h^m] / (C F[P]) with its exponent m and constant C.
    ``static='given'``: ``indentation_m`` is the absolute indentation (both runs referenced to
    their contact points).  ``static='self_consistent'``: it is known up to a constant, found
    from the DC identity mean(h^m) = C J0 mean(P) iterated with the fitted J0.
    ``order=None`` selects the Prony order by BIC; ``method`` is 'joint' or 'paper' (both are
    computed when ``paper`` is True).  ``negative``: 'raise' or 'clip' for negative h.
    Spectrum options as in ``compliance_spectrum``; fit options as in ``fit_prony``.

    Uncertainty: ``uncertainty`` holds the calibration stderrs (K_t, C_t, tip radius, nu;
    None = unknown) propagated into ``AnalysisResult.budget``; K_t and C_t need their nominal
    values in ``calibration`` (``analyze_deflections`` passes it).  ``dc_constraint=True``
    conditions the joint fit on J0 from the DC identity (absolute indentation only; off by
    default, see :func:`nbvs_ros.core.identification.uncertainty.constrain_J0`).

    Validity (:mod:`nbvs_ros.core.identification.validity`): the BIC search stops at
    ``supported_order(band)`` (one term per band decade plus one); an explicit larger
    ``order`` is fitted and flagged.  The result's ``warnings`` hold the coded findings; a
    constant force or indentation, samples beyond ``MAX_ABS_VALUE`` and the other bad inputs
    raise ``AnalysisInputError``.
    """
    try:
        indenter = as_indenter(tip)
    except ValueError as exc:
        raise AnalysisInputError(f"{exc}: pass an Indenter (or a Tip for the sphere)") from None
    p = _record("force", force_N)
    h = _record("indentation", indentation_m)
    if p.size != h.size:
        raise AnalysisInputError(
            f"force has {p.size} samples but indentation has {h.size}: pass records of the "
            "same run, sample by sample"
        )
    _check_common(p.size, float(sample_rate_Hz), float(cutoff_Hz))
    if method not in METHODS:
        raise AnalysisInputError(f"unknown method {method!r}: use one of {', '.join(METHODS)}")
    if weighting not in WEIGHTINGS:
        raise AnalysisInputError(
            f"unknown weighting {weighting!r}: use one of {', '.join(WEIGHTINGS)}"
        )
    if static not in STATIC_MODES:
        raise AnalysisInputError(
            f"unknown static mode {static!r}: use one of {', '.join(STATIC_MODES)}"
        )
    if negative not in ("raise", "clip"):
        raise AnalysisInputError(f"negative must be 'raise' or 'clip', got {negative!r}")
    if order is not None and not (isinstance(order, (int, np.integer)) and 1 <= order <= 12):
        raise AnalysisInputError(
            f"order must be an integer in 1..12, got {order!r}: omit it to choose the order by BIC"
        )
    if not np.any(p > 0):
        raise AnalysisInputError(
            "force is never positive: check the sign of the deflection, the calibration and "
            "that the tip was in contact"
        )
    if not p.mean() > 0:
        raise AnalysisInputError(
            f"mean force {p.mean():.3g} N is not positive: the tip must be pressed on the "
            "sample (use a preload larger than the force amplitude)"
        )
    if not np.any(h != 0):
        raise AnalysisInputError(
            "indentation is 0 in every sample: the soft and hard deflection records are "
            "identical (the same run twice?); pass the run replayed on the hard reference"
        )
    constant = constant_input_problem(p, h)
    if constant is not None:
        raise AnalysisInputError(constant)
    warnings: list[AnalysisWarning] = []
    band_lo = f_min_Hz if f_min_Hz is not None else default_band(p.size, float(sample_rate_Hz))[0]
    n_supported = supported_order((float(band_lo), float(cutoff_Hz)))
    if order is not None and order > n_supported:
        # an explicit order is kept (live sessions ask for one) but flagged; BIC is capped
        warnings.append(
            AnalysisWarning(
                "record_too_short",
                f"order {order} exceeds the {n_supported} terms the band "
                f"{band_lo:.3g}-{cutoff_Hz:g} Hz ({np.log10(cutoff_Hz / band_lo):.2g} decades) "
                "supports (one per decade plus one): lower the order or record longer",
            )
        )
    max_order = min(max_order, n_supported)

    C, m = indenter.constant, indenter.exponent
    spec_kw = _SpectrumKwargs(
        f_min_Hz=f_min_Hz,
        f_max_Hz=float(cutoff_Hz),
        bins_per_decade=bins_per_decade,
        spike_k=spike_k,
        spike_rel_floor=spike_rel_floor,
    )
    fit_kw = _FitKwargs(weighting=weighting, max_order=max_order)
    static_sol = None
    offset = 0.0
    if static == "self_consistent":

        def fit_J0(spec: ComplianceSpectrum) -> float:
            return fit_prony(spec, order=order, **fit_kw).series.J0_per_Pa

        try:
            static_sol = self_consistent_static(
                h, p, float(sample_rate_Hz), C, fit_J0, exponent=m, spectrum_kwargs=spec_kw
            )
        except ValueError as exc:
            raise AnalysisInputError(
                f"self-consistent static indentation failed: {exc}; "
                "check that force and indentation are in phase"
            ) from None
        offset = static_sol.offset_m
        if not static_sol.converged:
            warnings.append(
                AnalysisWarning(
                    "static_not_converged", "self-consistent static indentation did not converge"
                )
            )
        h = np.maximum(h + offset, 0.0)
    try:
        hm, n_clipped = indentation_power(h, m, negative=negative)
    except NegativeIndentationError as exc:
        raise AnalysisInputError(str(exc)) from None
    if n_clipped:
        warnings.append(
            AnalysisWarning(
                "indentation_clipped", f"{n_clipped} negative indentation samples clipped to 0"
            )
        )
    try:
        spectrum = compliance_spectrum(p, hm, float(sample_rate_Hz), C, exponent=m, **spec_kw)
    except ValueError as exc:
        raise AnalysisInputError(f"{exc}: use a longer record or a wider band") from None
    try:
        joint = fit_prony(spectrum, order=order, method="joint", **fit_kw)
        paper_fit = (
            fit_prony(spectrum, order=joint.order, method="paper", **fit_kw)
            if (paper or method == "paper")
            else None
        )
    except ValueError as exc:
        raise AnalysisInputError(f"{exc}: lower the order or use a longer record") from None
    if spectrum.n_spikes:
        warnings.append(
            AnalysisWarning(
                "spikes_downweighted",
                f"{spectrum.n_spikes} spectrum points flagged as spikes and down-weighted",
            )
        )
    dc = dc_compliance(spectrum) if static == "given" and not n_clipped else None
    dc_constrained = False
    if dc_constraint:
        if dc is None or joint.covariance is None:
            warnings.append(
                AnalysisWarning(
                    "dc_constraint_not_applied",
                    "DC constraint not applied: it needs absolute indentation without clipping",
                )
            )
        else:
            try:
                cs, ccov = constrain_J0(
                    joint.series, joint.covariance, dc.J0_per_Pa, dc.stderr_per_Pa
                )
            except ValueError as exc:
                warnings.append(AnalysisWarning("dc_constraint_not_applied", str(exc)))
            else:
                joint = replace(joint, series=cs, covariance=ccov)
                dc_constrained = True
    if method == "joint":
        fit = joint
    else:
        assert paper_fit is not None  # computed whenever method == 'paper'
        fit = paper_fit
    s = fit.series
    if static == "self_consistent" and static_sol is not None and not static_sol.converged:
        budget_warn: tuple[str, ...] = (
            "self-consistent static indentation did not converge: the calibration scaling "
            "(every J by C_t^(m-1)/(C K_t), taus fixed) holds only at a converged fixed point",
        )
    else:
        budget_warn = ()
    budget = propagate_calibration(
        s,
        fit.covariance,
        indenter_calibration_sources(
            indenter, uncertainty or CalibrationUncertainty(), calibration
        ),
        instantaneous_modulus_stderr_Pa=joint.instantaneous_modulus_stderr_Pa,
        relaxed_modulus_stderr_Pa=joint.relaxed_modulus_stderr_Pa,
        warnings=budget_warn,
    )
    warnings.extend(_validity(p, h, hm, indenter, spectrum, s, float(sample_rate_Hz)))
    t = creep_time_grid(s, n_creep_points)
    return AnalysisResult(
        spectrum=spectrum,
        fit=fit,
        joint_fit=joint,
        paper_fit=paper_fit,
        instantaneous_modulus_Pa=s.instantaneous_modulus_Pa,
        relaxed_modulus_Pa=s.relaxed_modulus_Pa,
        instantaneous_modulus_stderr_Pa=joint.instantaneous_modulus_stderr_Pa,
        relaxed_modulus_stderr_Pa=joint.relaxed_modulus_stderr_Pa,
        creep_time_s=t,
        creep_J_per_Pa=s.creep(t),
        static_offset_m=float(offset),
        static=static_sol,
        indenter=indenter,
        sample_rate_Hz=float(sample_rate_Hz),
        n_samples=int(p.size),
        cutoff_Hz=float(cutoff_Hz),
        n_clipped=n_clipped,
        warnings=tuple(warnings),
        budget=budget,
        J0_dc_per_Pa=None if dc is None else dc.J0_per_Pa,
        J0_dc_stderr_per_Pa=None if dc is None else dc.stderr_per_Pa,
        dc_constrained=dc_constrained,
    )


def _validity(
    p: NDArray[np.float64],
    h: NDArray[np.float64],
    hm: NDArray[np.float64],
    indenter: Indenter,
    spectrum: ComplianceSpectrum,
    series: PronySeries,
    sample_rate_Hz: float,
) -> list[AnalysisWarning]:
    """The checks of :mod:`nbvs_ros.core.identification.validity` on one analysed record."""
    return [
        *check_hertz_large_indentation(h, indenter.radius_m, indenter.kind),
        *check_loss_of_contact(p),
        *check_nonlinear_excitation(p, h),
        *check_low_coherence(p, hm, sample_rate_Hz, spectrum.band_Hz),
        *check_record_length(series, p.size / sample_rate_Hz, spectrum.band_Hz[0]),
        *check_units(p, h),
        *check_moduli(series.instantaneous_modulus_Pa, series.relaxed_modulus_Pa),
    ]


def analyze_deflections(
    defl_soft_V: ArrayLike,
    defl_hard_V: ArrayLike,
    sample_rate_Hz: float,
    calibration: Calibration | None = None,
    tip: Indenter | Tip | None = None,
    **kwargs,
) -> AnalysisResult:
    """``analyze_records`` on F = K_t C_t d_S (Eq. 6) and Z_I = C_t (d_H - d_S) (Eq. 7).

    ``defl_soft_V`` / ``defl_hard_V``: photodiode deflections (V) on the soft sample and the
    hard reference under the same input, each referenced to its own contact point (otherwise
    pass ``static='self_consistent'``).  Other keywords as in ``analyze_records``.
    """
    calibration = calibration if calibration is not None else Calibration()
    ds = _record("soft deflection", defl_soft_V)
    dh = _record("hard deflection", defl_hard_V)
    if ds.size != dh.size:
        raise AnalysisInputError(
            f"soft deflection has {ds.size} samples but hard deflection has {dh.size}: "
            "both runs must use the same input and length"
        )
    F = force_from_deflection(ds, calibration)
    Z = indentation_from_deflections(ds, dh, calibration)
    return analyze_records(F, Z, sample_rate_Hz, tip, calibration=calibration, **kwargs)
