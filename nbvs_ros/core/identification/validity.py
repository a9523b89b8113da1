"""Validity and plausibility checks of an analysis, each with a stable code.

A check returns a list of :class:`AnalysisWarning` (empty when the criterion holds);
:func:`check_analysed_record` runs them all, the analysis keeps them in the result.  Codes are
stable identifiers (for scripts reading ``nbvs analyze --json`` or ``results.json``); messages
are one line with the number that failed and what to do.

Codes:

* ``hertz_large_indentation`` (:func:`check_hertz_large_indentation`)
* ``loss_of_contact`` (:func:`check_loss_of_contact`)
* ``nonlinear_excitation`` (:func:`check_nonlinear_excitation`)
* ``low_coherence`` (:func:`check_low_coherence`)
* ``record_too_short`` (:func:`check_record_length`; :func:`supported_order` caps the order)
* ``implausible_units`` (:func:`check_units`, :func:`check_moduli`)
* ``constant_input`` is a refusal, not a warning: :func:`constant_input_problem` returns the
  message the analysis raises as ``AnalysisInputError``.

Codes of the analysis' own notes (no check function here): ``static_not_converged``,
``indentation_clipped``, ``spikes_downweighted``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..model.prony import PronySeries

if TYPE_CHECKING:  # pragma: no cover
    from ..model.indenter import Indenter
    from .compliance import ComplianceSpectrum

#: Largest mean indentation / tip radius for which the paraboloid (Hertz) law is used.
HERTZ_MAX_H_OVER_R = 0.1
#: Largest rms(P - mean P) / mean P and rms(h - mean h) / mean h of a "small" excitation.
NONLINEAR_MAX_RATIO = 0.25
#: Magnitude-squared coherence below which a bin counts as unreliable (SNR = 1).
COHERENCE_THRESHOLD = 0.5
#: Largest fraction of in-band bins allowed below ``COHERENCE_THRESHOLD``.
COHERENCE_MAX_FRACTION = 0.05
#: The record must last this many times the slowest fitted retardation time.
RECORD_MIN_TAU_RATIO = 5.0
#: Largest relative distance of the fitted Re jwJ at the band's low end from J0 (plateau).
PLATEAU_MAX_DEVIATION = 0.05
#: Two fitted taus closer than this factor are one term fitted twice.
TAU_MIN_SEPARATION = 1.2
#: Plausible moduli (Pa): soft gels (~1 Pa) to diamond (~1 TPa).
MODULUS_RANGE_PA = (1.0, 1e12)
#: Largest plausible AFM force (N) and indentation (m); above: nN or nm given as SI.
MAX_FORCE_N = 1e-5
MAX_INDENTATION_M = 1e-5
#: Smallest plausible mean indentation (m): below an atomic spacing.
MIN_INDENTATION_M = 1e-10
#: AC rms below this fraction of the mean is "constant" (no excitation).
CONSTANT_REL_RMS = 1e-6


@dataclass(frozen=True)
class AnalysisWarning:
    """One finding about the validity of a result.

    Attributes
    ----------
    code : str
        Stable identifier, e.g. ``'hertz_large_indentation'``.
    message : str
        One line: what was found (with the number) and what to do.
    """

    code: str
    message: str

    def to_dict(self) -> dict[str, str]:
        """``{"code": ..., "message": ...}`` (the JSON layout)."""
        return {"code": self.code, "message": self.message}

    def __str__(self) -> str:
        return f"[{self.code}] {self.message}"


def check_hertz_large_indentation(
    indentation_m: ArrayLike,
    radius_m: float,
    geometry: str = "paraboloid",
    limit: float = HERTZ_MAX_H_OVER_R,
) -> list[AnalysisWarning]:
    """Paraboloid (Hertz) contact used beyond small indentations.

    Criterion: for ``geometry == 'paraboloid'``, warn when mean(h) / R > ``limit`` (0.1).
    Hertz replaces the sphere by the paraboloid z = r^2 / (2R), which holds while the contact
    radius a = sqrt(R h) is small against R; at h = 0.1 R, a = 0.32 R and the sphere's force
    is already a few per cent below the paraboloid law, growing quickly beyond.  Other
    geometries (cone, flat punch) have no such limit here.

    Parameters
    ----------
    indentation_m : array_like
        Absolute indentation h(t) (m).
    radius_m : float
        Tip radius R (m).
    geometry : str, optional
        Indenter model used by the analysis; only ``'paraboloid'`` is checked.
    limit : float, optional
        Largest accepted mean(h) / R (dimensionless).

    Returns
    -------
    list of AnalysisWarning
        ``hertz_large_indentation`` with h/R, or empty.
    """
    if geometry != "paraboloid":
        return []
    h_mean = float(np.mean(np.asarray(indentation_m, dtype=float)))
    ratio = h_mean / float(radius_m)
    if not ratio > limit:
        return []
    return [
        AnalysisWarning(
            "hertz_large_indentation",
            f"mean indentation {h_mean * 1e9:.4g} nm is {ratio:.2g} x the tip radius "
            f"{radius_m * 1e9:.4g} nm (h/R = {ratio:.2g} > {limit:g}): the paraboloid (Hertz) "
            "law does not hold; use a cone model or a lower preload",
        )
    ]


def check_loss_of_contact(
    force_N: ArrayLike, runs: Mapping[str, ArrayLike] | None = None
) -> list[AnalysisWarning]:
    """Samples where the tip may have lost contact.

    Criterion: any sample with P <= 0 (the cantilever pulls or is free: the Lee-Radok law
    and the contact model assume compressive contact throughout).

    Parameters
    ----------
    force_N : array_like
        Force record P(t) (N) analysed.
    runs : mapping of str to array_like, optional
        Force records (N) of individual runs (e.g. ``{"soft": ..., "it3": ...}``); when given,
        the counts are reported per run instead of for ``force_N``.

    Returns
    -------
    list of AnalysisWarning
        One ``loss_of_contact`` with the counts, or empty.
    """
    records = dict(runs) if runs else {"": force_N}
    parts = []
    total = 0
    for name, rec in records.items():
        p = np.asarray(rec, dtype=float)
        k = int(np.count_nonzero(p <= 0))
        if k:
            total += k
            where = f" in run {name}" if name else ""
            parts.append(f"{k} of {p.size} samples{where}")
    if not total:
        return []
    return [
        AnalysisWarning(
            "loss_of_contact",
            f"force <= 0 in {', '.join(parts)} (possible loss of contact): "
            "raise the preload or lower the force amplitude",
        )
    ]


def check_nonlinear_excitation(
    force_N: ArrayLike, indentation_m: ArrayLike, limit: float = NONLINEAR_MAX_RATIO
) -> list[AnalysisWarning]:
    """Excitation too large for the linear, small-perturbation analysis.

    Criterion: rms(P - mean P) / mean P > ``limit`` or rms(h - mean h) / mean h > ``limit``
    (both 0.25).  Justification: (i) a Gaussian force whose rms is 0.25 of the preload
    reaches zero at 4 sigma (about 3e-5 of the samples), so beyond it loss of contact is no
    longer rare; (ii) the Lee-Radok solution holds for a contact area that does not shrink
    (Ting's problem otherwise); the compliance is still estimated correctly when the
    indentation stays near its static value, and an rms of 0.25 of it moves the contact radius
    a = sqrt(R h) by about +-12 % rms; (iii) the linear-viscoelastic model assumes small strains
    about the static state.  The paper's case (0.5 nN rms on 3 nN) is at 0.17.

    Parameters
    ----------
    force_N, indentation_m : array_like
        Force P(t) (N) and absolute indentation h(t) (m).
    limit : float, optional
        Largest accepted rms / mean ratio (dimensionless).

    Returns
    -------
    list of AnalysisWarning
        ``nonlinear_excitation`` with both ratios, or empty.
    """
    p = np.asarray(force_N, dtype=float)
    h = np.asarray(indentation_m, dtype=float)
    rp = float(np.std(p) / np.mean(p)) if np.mean(p) > 0 else float("inf")
    rh = float(np.std(h) / np.mean(h)) if np.mean(h) > 0 else float("inf")
    if not (rp > limit or rh > limit):
        return []
    return [
        AnalysisWarning(
            "nonlinear_excitation",
            f"force rms / preload = {rp:.2g}, AC / static indentation = {rh:.2g} "
            f"(limit {limit:g}): the excitation is too large for a linear analysis about the "
            "static contact; lower the force amplitude or raise the preload",
        )
    ]


def check_low_coherence(
    force_N: ArrayLike,
    h32: ArrayLike,
    sample_rate_Hz: float,
    band_Hz: tuple[float, float],
    threshold: float = COHERENCE_THRESHOLD,
    max_fraction: float = COHERENCE_MAX_FRACTION,
) -> list[AnalysisWarning]:
    """Bins of the band where h^{3/2} is not explained linearly by P.

    Criterion: the Welch magnitude-squared coherence gamma^2(f) of P and h^{3/2}
    (:func:`nbvs_ros.core.identification.spectra.frequency_response`) is below ``threshold`` (0.5,
    i.e. a
    signal-to-noise power ratio below 1 in that bin) in more than ``max_fraction`` (5 %) of
    the Welch bins inside ``band_Hz``.  A noise-free linear record has gamma^2 = 1.

    Parameters
    ----------
    force_N : array_like
        Force P(t) (N).
    h32 : array_like
        h(t)^{3/2} (m^{3/2}), same length.
    sample_rate_Hz : float
        Sample rate (Hz).
    band_Hz : tuple of float
        Fitted band (f_lo, f_hi) (Hz).
    threshold, max_fraction : float, optional
        Coherence threshold and largest accepted fraction of bins below it.

    Returns
    -------
    list of AnalysisWarning
        ``low_coherence`` with the count and frequency range, or empty.
    """
    # scipy.signal (~2 s); only this check needs it
    from .spectra import frequency_response  # noqa: PLC0415

    p = np.asarray(force_N, dtype=float)
    y = np.asarray(h32, dtype=float)
    if p.size < 512:
        return []
    fr = frequency_response(p, y, sample_rate_Hz)
    sel = (fr.freq_Hz >= band_Hz[0]) & (fr.freq_Hz <= band_Hz[1])
    if not np.any(sel):
        return []
    coh = fr.coherence[sel]
    f = fr.freq_Hz[sel]
    low = coh < threshold
    k = int(np.count_nonzero(low))
    if k <= max_fraction * coh.size:
        return []
    return [
        AnalysisWarning(
            "low_coherence",
            f"coherence of force and h^3/2 below {threshold:g} in {k} of {coh.size} bins "
            f"({f[low].min():.3g}-{f[low].max():.4g} Hz): the compliance there is mostly "
            "noise; average more periods, raise the force amplitude or narrow the band",
        )
    ]


def supported_order(band_Hz: tuple[float, float]) -> int:
    """Highest Prony order the band can support: one retardation time per decade, plus one.

    Criterion: a term's corner 1/(2 pi tau) must fall inside the band to be identified, and
    neighbouring taus need about a decade between them to be told apart (Table II: four taus
    in four decades, 0.5-4500 Hz); so n <= floor(log10(f_hi / f_lo)) + 1.

    Parameters
    ----------
    band_Hz : tuple of float
        Fitted band (f_lo, f_hi) (Hz).

    Returns
    -------
    int
        At least 1.
    """
    decades = float(np.log10(band_Hz[1] / band_Hz[0]))
    return max(1, int(np.floor(decades + 1e-9)) + 1)


def check_record_length(
    series: PronySeries,
    duration_s: float,
    f_low_Hz: float | None = None,
    min_ratio: float = RECORD_MIN_TAU_RATIO,
    min_separation: float = TAU_MIN_SEPARATION,
    max_deviation: float = PLATEAU_MAX_DEVIATION,
) -> list[AnalysisWarning]:
    """Fitted retardation times and a relaxed compliance the record cannot determine.

    Criteria (any one warns):

    * the record is shorter than ``min_ratio`` (5) times the slowest fitted tau (the creep
      has not relaxed within the record);
    * the fitted storage part at the band's low end, Re jwJ(2 pi f_low), differs from J0 by
      more than ``max_deviation`` (5 %) of J0: the data never reach the relaxed plateau, so
      J0 = J(inf) and the relaxed modulus are an extrapolation (and slower terms that the
      record cannot see are missing; their stated standard errors do not include this).
      Table II's series is 0.14 % from J0 at 0.5 Hz (the 6 s record's band start), 4.3 % at
      3 Hz (1 s) and 21 % at 15 Hz (0.2 s; the fit of that record misses the relaxed modulus by
      15 % and is at 12 %);
    * two fitted taus are within a factor ``min_separation`` (1.2) of each other (one term
      fitted twice: the order is not supported by the data).

    Parameters
    ----------
    series : PronySeries
        Fitted series (J in 1/Pa, taus in s).
    duration_s : float
        Record length (s).
    f_low_Hz : float, optional
        Low end of the fitted band (Hz); without it the plateau is not checked.
    min_ratio, min_separation, max_deviation : float, optional
        Thresholds (dimensionless).

    Returns
    -------
    list of AnalysisWarning
        ``record_too_short``, or empty.
    """
    taus = np.sort(np.asarray(series.tau_s, dtype=float))
    problems = []
    if taus.size and duration_s < min_ratio * taus[-1]:
        problems.append(
            f"the record ({duration_s:.3g} s) is shorter than {min_ratio:g} x the slowest "
            f"fitted tau ({taus[-1]:.3g} s)"
        )
    if f_low_Hz is not None and series.J0_per_Pa != 0:
        re_low = float(np.real(series.scaled_complex(np.array([2 * np.pi * f_low_Hz]))[0]))
        dev = abs(re_low - series.J0_per_Pa) / abs(series.J0_per_Pa)
        if dev > max_deviation:
            problems.append(
                f"the fitted storage compliance at the lowest frequency {f_low_Hz:.3g} Hz is "
                f"{dev:.1%} from J0 (the relaxed plateau is not reached within the band)"
            )
    if taus.size > 1 and np.any(taus[1:] / taus[:-1] < min_separation):
        problems.append(f"fitted taus coincide ({', '.join(f'{t:.3g}' for t in taus)} s)")
    if not problems:
        return []
    return [
        AnalysisWarning(
            "record_too_short",
            "; ".join(problems)
            + ": the relaxed modulus and the slow terms are not determined; record longer "
            "or fit a lower order",
        )
    ]


def check_units(force_N: ArrayLike, indentation_m: ArrayLike) -> list[AnalysisWarning]:
    """Force or indentation magnitudes that suggest nN or nm written as N or m.

    Criterion: max |P| > 1e-5 N (10 uN, beyond AFM cantilever forces; nN given as N read
    ~1e-9 N as ~1 N), max h > 1e-5 m (10 um; nm given as m), or mean h < 1e-10 m (below an
    atomic spacing, e.g. m given as nm... or an indentation that is not referenced to the
    contact point).

    Parameters
    ----------
    force_N, indentation_m : array_like
        Force (N) and absolute indentation (m).

    Returns
    -------
    list of AnalysisWarning
        ``implausible_units`` per finding, or empty.
    """
    p = np.asarray(force_N, dtype=float)
    h = np.asarray(indentation_m, dtype=float)
    out = []
    pmax = float(np.max(np.abs(p)))
    if pmax > MAX_FORCE_N:
        out.append(
            AnalysisWarning(
                "implausible_units",
                f"force reaches {pmax:.3g} N, beyond AFM forces (> {MAX_FORCE_N:g} N): values "
                "in nN written as N? convert the force to newtons",
            )
        )
    hmax = float(np.max(h))
    if hmax > MAX_INDENTATION_M:
        out.append(
            AnalysisWarning(
                "implausible_units",
                f"indentation reaches {hmax:.3g} m, beyond AFM indentations "
                f"(> {MAX_INDENTATION_M:g} m): values in nm written as m? convert the "
                "indentation to metres",
            )
        )
    hmean = float(np.mean(h))
    if hmean < MIN_INDENTATION_M:
        out.append(
            AnalysisWarning(
                "implausible_units",
                f"mean indentation {hmean:.3g} m is below an atomic spacing "
                f"({MIN_INDENTATION_M:g} m): check the units and that the indentation is "
                "referenced to the contact point",
            )
        )
    return out


def check_moduli(instantaneous_Pa: float, relaxed_Pa: float) -> list[AnalysisWarning]:
    """Moduli outside the range of real materials.

    Criterion: 1/J(0) or 1/J(inf) outside [1 Pa, 1 TPa] (soft hydrogels to diamond), or not
    finite.  A negative modulus means the fit is not a creep compliance.

    Parameters
    ----------
    instantaneous_Pa, relaxed_Pa : float
        1/J(0) and 1/J(inf) (Pa).

    Returns
    -------
    list of AnalysisWarning
        ``implausible_units``, or empty.
    """
    lo, hi = MODULUS_RANGE_PA
    bad = [
        f"{name} {v / 1e6:.4g} MPa"
        for name, v in (("1/J(0) =", instantaneous_Pa), ("1/J(inf) =", relaxed_Pa))
        if not (np.isfinite(v) and lo <= v <= hi)
    ]
    if not bad:
        return []
    return [
        AnalysisWarning(
            "implausible_units",
            f"{' and '.join(bad)} outside {lo:g} Pa - {hi / 1e12:g} TPa: check the units "
            "of force (N), indentation (m) and tip radius (m)",
        )
    ]


def constant_input_problem(force_N: ArrayLike, indentation_m: ArrayLike) -> str | None:
    """Message when a record carries no excitation (None otherwise).

    Criterion: rms(x - mean x) <= 1e-6 |mean x| for the force or the indentation (a constant
    record up to rounding: the compliance spectrum is 0/0 and any fitted modulus is noise).
    The analysis raises it as ``AnalysisInputError`` (code ``constant_input``).

    Parameters
    ----------
    force_N, indentation_m : array_like
        Force (N) and indentation (m).

    Returns
    -------
    str or None
        One line naming the record and the fix.
    """
    for name, rec in (("force", force_N), ("indentation", indentation_m)):
        x = np.asarray(rec, dtype=float)
        if float(np.std(x)) <= CONSTANT_REL_RMS * abs(float(np.mean(x))):
            return (
                f"{name} is constant ({float(np.mean(x)):.4g} in every sample up to rounding): "
                "there is no excitation to analyse; pass the record of the white-noise run"
            )
    return None


def check_analysed_record(
    force_N: ArrayLike,
    indentation_m: ArrayLike,
    h_power: ArrayLike,
    indenter: Indenter,
    spectrum: ComplianceSpectrum,
    series: PronySeries,
    sample_rate_Hz: float,
) -> list[AnalysisWarning]:
    """Every check of this module on one analysed record (``h_power``: h^m of the indenter)."""
    p = np.asarray(force_N, dtype=float)
    h = np.asarray(indentation_m, dtype=float)
    return [
        *check_hertz_large_indentation(h, indenter.radius_m, indenter.kind),
        *check_loss_of_contact(p),
        *check_nonlinear_excitation(p, h),
        *check_low_coherence(p, h_power, sample_rate_Hz, spectrum.band_Hz),
        *check_record_length(series, p.size / sample_rate_Hz, spectrum.band_Hz[0]),
        *check_units(p, h),
        *check_moduli(series.instantaneous_modulus_Pa, series.relaxed_modulus_Pa),
    ]
