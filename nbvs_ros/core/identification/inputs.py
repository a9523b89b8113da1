"""What the analysis takes: its options, its input checks and ``AnalysisInputError``.

The options of :func:`~nbvs_ros.core.identification.analysis.analyze_records` come in four
frozen groups: :class:`FitOptions` (Prony order, method, weighting), :class:`SpectrumOptions`
(band and binning), :class:`StaticOptions` (how the static indentation is known) and
:class:`CalibrationInputs` (nominal calibration and its standard errors).  The checks refuse a
bad record, timing, option or contact with ``AnalysisInputError``: one line naming the problem
and the fix.  ``make_tip``, ``make_indenter`` and ``make_calibration`` build the rig constants
with the same error for the CLI and the nodes.  ``grouped_options`` turns the flat spellings of
the CLI flags and ROS parameters (``order=4, cutoff_Hz=4500, static='self_consistent'``) into
the four groups.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...errors import NbvsError
from ..model.indenter import Indenter
from ..model.rig import Calibration, Sampling, Tip, as_indenter
from .compliance import default_band
from .prony_fit import MAX_ORDER, METHODS, WEIGHTINGS
from .uncertainty import CalibrationUncertainty
from .validity import constant_input_problem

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


# --------------------------------------------------------------------------- options


@dataclass(frozen=True)
class FitOptions:
    """How the spectrum is fitted (:func:`~nbvs_ros.core.identification.prony_fit.fit_prony`).

    Attributes
    ----------
    order : int or None
        Prony order n (1..12); None selects it by BIC, capped at the order the band supports
        (:func:`~nbvs_ros.core.identification.validity.supported_order`).
    method : str
        'joint' (Re and Im in one fit) or 'paper' (the paper's separate fits, averaged).
    weighting : str
        'auto', 'adaptive', 'inverse_variance', 'relative' or 'uniform' (see ``fit_prony``).
    max_order : int
        Highest order the BIC search tries (default 6).
    paper : bool
        Also compute the paper method's fit (always done when ``method`` is 'paper').
    dc_constraint : bool
        Condition the joint fit on J0 from the DC identity (absolute indentation only; off by
        default, see :func:`~nbvs_ros.core.identification.dc_identity.constrain_J0`).
    n_creep_points : int
        Points of the J(t) curve of the result.
    """

    order: int | None = None
    method: str = "joint"
    weighting: str = "auto"
    max_order: int = 6
    paper: bool = True
    dc_constraint: bool = False
    n_creep_points: int = 200


@dataclass(frozen=True)
class SpectrumOptions:
    """How the records become the spectrum jw J(jw) (:func:`.compliance.compliance_spectrum`).

    Attributes
    ----------
    cutoff_Hz : float
        Upper end of the band (Hz): the trajectory's cutoff (default
        :class:`~nbvs_ros.core.model.rig.Sampling`'s).
    f_min_Hz : float or None
        Lower end of the band (Hz); None = 3 record-resolution bins.
    bins_per_decade : float
        Log-spaced spectrum points per decade.
    spike_k, spike_rel_floor : float
        Spike flags: a point is a spike beyond ``spike_k`` robust sigmas and a relative
        deviation ``spike_rel_floor`` from its local trend.
    """

    cutoff_Hz: float = _SAMPLING.cutoff_Hz
    f_min_Hz: float | None = None
    bins_per_decade: float = 20.0
    spike_k: float = 5.0
    spike_rel_floor: float = 0.01

    def spectrum_kwargs(self) -> dict[str, Any]:
        """The keyword arguments of :func:`.compliance.compliance_spectrum` they set."""
        return {
            "f_min_Hz": self.f_min_Hz,
            "f_max_Hz": float(self.cutoff_Hz),
            "bins_per_decade": self.bins_per_decade,
            "spike_k": self.spike_k,
            "spike_rel_floor": self.spike_rel_floor,
        }


@dataclass(frozen=True)
class StaticOptions:
    """How the static indentation is known and what negative indentation samples mean.

    Attributes
    ----------
    mode : str
        'given': the indentation is absolute (both runs referenced to their contact points).
        'self_consistent': it is known up to a constant, found from the DC identity
        mean(h^m) = C J0 mean(P) iterated with the fitted J0
        (:func:`~nbvs_ros.core.identification.static.self_consistent_static`).
    negative : str
        'raise' (default: negative h is refused) or 'clip' (set to 0, counted and warned).
    """

    mode: str = "given"
    negative: str = "raise"


@dataclass(frozen=True)
class CalibrationInputs:
    """The calibration behind the records and its standard errors (the uncertainty budget).

    Attributes
    ----------
    calibration : Calibration or None
        Nominal K_t (N/m) and C_t (m/V).  ``analyze_deflections`` converts with it (default
        :class:`~nbvs_ros.core.model.rig.Calibration`); for ``analyze_records`` it only gives
        the budget the nominal values its K_t and C_t errors are relative to (None: those
        sources are unknown).
    uncertainty : CalibrationUncertainty or None
        Standard errors of K_t, C_t, the indenter's size and nu (None: all unknown).
    """

    calibration: Calibration | None = None
    uncertainty: CalibrationUncertainty | None = None


#: Flat option names whose group field is spelled differently (``grouped_options``).
_RENAMED = {"static": ("static", "mode"), "negative": ("static", "negative")}
_GROUPS: dict[str, type] = {
    "fit": FitOptions,
    "spectrum": SpectrumOptions,
    "static": StaticOptions,
    "calibration": CalibrationInputs,
}


def grouped_options(**flat: Any) -> dict[str, Any]:
    """The option groups of ``analyze_records`` from flat keywords (CLI flags, ROS parameters).

    Each keyword is a field of one group (``order``, ``method``, ... of :class:`FitOptions`,
    ``cutoff_Hz``, ``f_min_Hz``, ... of :class:`SpectrumOptions`, ``calibration`` and
    ``uncertainty`` of :class:`CalibrationInputs`), except ``static`` (the static mode) and
    ``negative`` of :class:`StaticOptions`.  Returns ``{"fit": ..., "spectrum": ...,
    "static": ..., "calibration": ...}`` to pass as ``analyze_records(..., **groups)``.
    """
    where = {f.name: (group, f.name) for group, cls in _GROUPS.items() for f in fields(cls)}
    del where["mode"]  # spelled 'static' (the CLI's and the ROS parameter's name)
    where.update(_RENAMED)
    values: dict[str, dict[str, Any]] = {group: {} for group in _GROUPS}
    for name, value in flat.items():
        if name not in where:
            raise AnalysisInputError(
                f"unknown analysis option {name!r}: use one of {', '.join(sorted(where))}"
            )
        group, field_name = where[name]
        values[group][field_name] = value
    return {group: cls(**values[group]) for group, cls in _GROUPS.items()}


# --------------------------------------------------------------------------- rig constants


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


# --------------------------------------------------------------------------- checks


def checked_record(name: str, x: ArrayLike) -> NDArray[np.float64]:
    """``x`` as a 1-D float record: numeric, finite, no |sample| beyond ``MAX_ABS_VALUE``."""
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


def _check_timing(n: int, sample_rate_Hz: float, cutoff_Hz: float) -> None:
    """A positive rate, a cutoff below Nyquist, enough samples for a decade of band."""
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


def checked_indenter(tip: Indenter | Tip | None) -> Indenter:
    """The indenter of ``tip`` (None: the paper's spherical tip)."""
    try:
        return as_indenter(tip)
    except ValueError as exc:
        raise AnalysisInputError(f"{exc}: pass an Indenter (or a Tip for the sphere)") from None


def checked_records(
    force_N: ArrayLike, indentation_m: ArrayLike, sample_rate_Hz: float, cutoff_Hz: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The force and indentation records, checked alone, together and against the timing."""
    p = checked_record("force", force_N)
    h = checked_record("indentation", indentation_m)
    if p.size != h.size:
        raise AnalysisInputError(
            f"force has {p.size} samples but indentation has {h.size}: pass records of the "
            "same run, sample by sample"
        )
    _check_timing(p.size, float(sample_rate_Hz), float(cutoff_Hz))
    return p, h


def check_options(fit: FitOptions, static: StaticOptions) -> None:
    """Known method, weighting, static mode and negative rule; an order in 1..MAX_ORDER."""
    if fit.method not in METHODS:
        raise AnalysisInputError(f"unknown method {fit.method!r}: use one of {', '.join(METHODS)}")
    if fit.weighting not in WEIGHTINGS:
        raise AnalysisInputError(
            f"unknown weighting {fit.weighting!r}: use one of {', '.join(WEIGHTINGS)}"
        )
    if static.mode not in STATIC_MODES:
        raise AnalysisInputError(
            f"unknown static mode {static.mode!r}: use one of {', '.join(STATIC_MODES)}"
        )
    if static.negative not in ("raise", "clip"):
        raise AnalysisInputError(f"negative must be 'raise' or 'clip', got {static.negative!r}")
    order = fit.order
    if order is not None and not (isinstance(order, (int, np.integer)) and 1 <= order <= MAX_ORDER):
        raise AnalysisInputError(
            f"order must be an integer in 1..{MAX_ORDER}, got {order!r}: omit it to choose the "
            "order by BIC"
        )


def check_contact(p: NDArray[np.float64], h: NDArray[np.float64]) -> None:
    """The records must be of a tip pressed on the sample, with a real indentation."""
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
