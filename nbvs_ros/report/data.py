"""Session-level numbers of a report: which iteration to show and the z-axis response.

Thin adapters from :class:`~nbvs_ros.session_data.SessionData` to the array numerics of
:mod:`nbvs_ros.core.identification.spectra`; both the figures and ``results.json`` take their
numbers here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..core.calibration.sensitivity import SensitivityFitError, contact_line
from ..core.calibration.thermal import ThermalFitError, fit_sho, sho_psd, thermal_psd
from ..core.identification.spectra import FrequencyResponse, frequency_response

if TYPE_CHECKING:  # pragma: no cover
    from ..session_data import CalibrationRecord, ForceCurveRecord, IterationData, SessionData

__all__ = [
    "CalibrationPSD",
    "calibration_psd",
    "force_curve_line",
    "select_iteration",
    "session_frequency_response",
]


def select_iteration(session: SessionData, iteration: int | None = None) -> IterationData | None:
    """The iteration ``iteration`` (Table I numbering), or the best-E2 one with a recorded
    run (ties: the last); None when no iteration has a run."""
    with_run = [it for it in session.iterations if it.run is not None]
    if iteration is not None:
        for it in session.iterations:
            if it.iteration == iteration:
                if it.run is None:
                    raise ValueError(f"iteration {iteration} has no recorded run")
                return it
        raise ValueError(
            f"no iteration {iteration}: the session has "
            f"{[it.iteration for it in session.iterations]}"
        )
    if not with_run:
        return None
    best = min(it.e2_percent for it in with_run)
    return [it for it in with_run if it.e2_percent == best][-1]


def session_frequency_response(session: SessionData) -> FrequencyResponse:
    """z-axis response drive (V) -> deflection (m) on the hard reference (Welch H1)."""
    r = session.hard_run
    return frequency_response(r.drive_V, r.deflection_m, r.sample_rate_Hz)


@dataclass(frozen=True)
class CalibrationPSD:
    """The thermal record's Welch PSD and the SHO + floor model drawn over it.

    ``source`` says where the model's (A, f0, Q, B) come from: "recorded" (the live fit's
    parameters in the calibration result: the PSD here is recomputed with the same
    :func:`~nbvs_ros.core.calibration.thermal.thermal_psd` call, so it is the PSD that was fitted),
    "refit" (:func:`~nbvs_ros.core.calibration.thermal.fit_sho` on this PSD, when the result lacks
    them)
    or "" (no model: ``note`` says why).
    """

    f_Hz: NDArray[np.float64]
    psd_V2_per_Hz: NDArray[np.float64]
    n_averages: float
    model_V2_per_Hz: NDArray[np.float64] | None
    params: tuple[float, float, float, float] | None  # A (V^2/Hz), f0 (Hz), Q, B (V^2/Hz)
    band_Hz: tuple[float, float] | None
    source: str
    note: str = ""


def _nonneg(x: object) -> float | None:
    """``x`` as a float if it is a finite number >= 0, else None."""
    if isinstance(x, bool) or not isinstance(x, int | float):
        return None
    v = float(x)
    return v if math.isfinite(v) and v >= 0 else None


def _recorded_sho(
    record: CalibrationRecord,
) -> tuple[tuple[float, float, float, float], tuple[float, float]] | None:
    """(A, f0, Q, B) and the band of the live fit, from the result; None if not all valid."""
    r, d = record.result or {}, record.details
    vals = [
        _nonneg(d.get("amplitude_V2_per_Hz")),
        _nonneg(r.get("f0_Hz")),
        _nonneg(r.get("Q")),
        _nonneg(d.get("floor_V2_per_Hz")),
    ]
    band = d.get("band_Hz")
    if not (isinstance(band, list | tuple) and len(band) == 2):
        return None
    lo, hi = _nonneg(band[0]), _nonneg(band[1])
    if lo is None or hi is None or not lo < hi:
        return None
    a, f0, q, b = vals
    if a is None or f0 is None or q is None or b is None or not (a > 0 and f0 > 0 and q > 0):
        return None
    return (a, f0, q, b), (lo, hi)


def calibration_psd(record: CalibrationRecord) -> CalibrationPSD | None:
    """PSD and SHO model of the recorded thermal tune; None without a usable thermal record."""
    th = record.thermal
    if th is None:
        return None
    try:
        f, p, n_avg = thermal_psd(th.photodiode_V, th.sample_rate_Hz)
    except ThermalFitError:
        return None
    rec = _recorded_sho(record)
    if rec is not None:
        params, band = rec
        return CalibrationPSD(f, p, n_avg, sho_psd(f, *params), params, band, "recorded")
    try:
        fit = fit_sho(f, p, n_avg)
    except ThermalFitError as exc:
        return CalibrationPSD(f, p, n_avg, None, None, None, "", f"no SHO model: {exc}")
    params = (fit.amplitude_V2_per_Hz, fit.resonance_Hz, fit.quality_factor, fit.floor_V2_per_Hz)
    note = "the recorded result has no usable fit parameters: refitted"
    return CalibrationPSD(f, p, n_avg, sho_psd(f, *params), params, fit.band_Hz, "refit", note)


def force_curve_line(curve: ForceCurveRecord) -> tuple[float, float] | None:
    """(intercept a (V), free level V_free (V)) of the recorded contact line
    V = V_free + slope (z - z_c); None when the curve has no usable fit."""
    if not curve.fitted.any():
        return None
    sem = curve.photodiode_sem_V
    if sem is not None and not np.all(sem[curve.fitted] > 0):
        sem = None
    try:
        return contact_line(
            curve.z_m, curve.photodiode_V, curve.fitted, curve.slope_V_per_m, curve.contact_z_m, sem
        )
    except SensitivityFitError:
        return None
