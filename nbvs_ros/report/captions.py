"""Which figures a session report has, and their captions: one spec per figure (file,
title, the drawing function, the caption built from the session and its results), and the
calibration figures' captions."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from . import figures as F
from .data import calibration_psd, select_iteration

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from ..session_data import CalibrationRecord, SessionData


@dataclass(frozen=True)
class FigureSpec:
    file: str
    title: str
    make: Callable[[SessionData], Figure]
    caption: Callable[[SessionData, Mapping[str, Any]], str]
    needs_analysis: bool = False
    needs_runs: bool = True  # needs the drive and the MIIC iterations (not a bare record)


def _best(session: SessionData) -> str:
    it = select_iteration(session)
    if it is None:
        return "the learned input's soft-sample record"
    return (
        f"iteration {it.iteration} (lowest E2 = {it.e2_percent:.3g} %, "
        f"E∞ = {it.einf_percent:.3g} %)"
    )


def _cap_tracking(s: SessionData, r: Mapping[str, Any]) -> str:
    t0, t1 = F.zoom_window(s.desired_force_N.size / s.sample_rate_Hz)
    return (
        f"Paper Fig. 4. Force tracking of the band-limited white-noise trajectory "
        f"({s.cutoff_Hz:g} Hz cutoff) by MIIC, {_best(s)}. (a) Desired force z_d and "
        f"measured force F = K_t C_t d_S over the whole record, drawn as a min/max "
        f"envelope (every extreme sample kept); the shaded bar marks the zoom window. "
        f"(b) Zoom t in [{t0:g}, {t1:g}] s at the full sample rate. (c) Tracking error "
        f"F - z_d in the zoom window."
    )


def _cap_errors(s: SessionData, r: Mapping[str, Any]) -> str:
    return (
        "Table I as a plot: relative rms error E2 and relative maximum error E∞ per MIIC "
        "iteration (1 = the run of u_0). Solid: the AC part, errors relative to the "
        "fluctuating part z_d - mean(z_d) (comparable with the paper's Table I; the learner "
        "stops on the AC-part E2); dashed: the whole signal, relative to z_d with its "
        "preload (diluted: ~6x for 0.5 nN rms on 3 nN). Labels: AC-part E2 values."
    )


def _cap_freq(s: SessionData, r: Mapping[str, Any]) -> str:
    z = r.get("z_axis") or {}
    bw = z.get("bandwidth_Hz")
    bw_txt = (
        f"the first -3 dB crossing is at {bw:.0f} Hz (paper: 1.27 kHz)"
        if bw
        else "the gain never falls 3 dB below its low-frequency value"
    )
    return (
        "Paper Fig. 5, identified from this session's own data: Welch H1 estimate of the "
        "z-axis response from the piezo drive voltage to the cantilever deflection on the "
        f"hard reference, magnitude in dB re 1 nm/V, unwrapped phase and coherence; "
        f"{bw_txt}. Grey: coherence below 0.9; above the trajectory cutoff the drive "
        "carries no power, so the response is not identifiable there. The estimate "
        "includes the piezo hysteresis as distortion (coherence < 1) and the DAQ delay."
    )


def _cap_psd(s: SessionData, r: Mapping[str, Any]) -> str:
    return (
        f"Paper Fig. 6. (a) Welch power spectral density of the desired force and the "
        f"tracked force ({_best(s)}); (b) PSD of the tracking error F - z_d with the "
        f"desired PSD for reference (same axes)."
    )


def _cap_defl(s: SessionData, r: Mapping[str, Any]) -> str:
    h = s.indentation_m
    return (
        "Paper Fig. 7. (a) Cantilever deflection on the soft sample d_S and on the hard "
        "reference d_H under the same learned input (normal load included, min/max "
        "envelope); (b) zoom at the full sample rate; (c) indentation Z_I = d_H - d_S "
        f"(Eq. 7) in the zoom window. Over the whole record the indentation is "
        f"{'always positive' if h.min() > 0 else 'NOT always positive'} "
        f"(min {h.min() * 1e9:.4g} nm, mean {h.mean() * 1e9:.4g} nm)."
    )


def _cap_io(s: SessionData, r: Mapping[str, Any]) -> str:
    return (
        "Paper Fig. 8. Amplitude spectra (single-sided, per rfft bin of the whole record, "
        "min/max envelope on the log frequency axis) of (a) the applied force P(t) and "
        "(b) the indentation h(t), the input and output of the identification."
    )


def _cap_compl(s: SessionData, r: Mapping[str, Any]) -> str:
    sp = s.analysis.spectrum  # type: ignore[union-attr]
    spikes = (
        f"{sp.n_spikes} groups were flagged as spikes (circled) and down-weighted in the fit"
        if sp.n_spikes
        else "no group was flagged as a spike"
    )
    ind = s.analysis.indenter  # type: ignore[union-attr]
    law = (
        "F[h^(3/2)]/(C1 F[P]) "
        if ind.kind == "paraboloid"
        else f"F[h^{ind.exponent:g}]/(C F[P]) for the {ind.label} "
    )
    return (
        f"Paper Fig. 9. Frequency-scaled complex compliance jωJ(jω) = {law}"
        "(Eq. 8 multiplied by jω, numpy e^(-jωt) convention): (a) storage part "
        "J'(ω) = Re, (b) loss part J''(ω) = -Im. Grey dots: every raw rfft bin; blue: "
        f"log-binned H1 estimates ({len(sp)} groups) with ±1 standard error; {spikes}."
    )


def _cap_fit(s: SessionData, r: Mapping[str, Any]) -> str:
    a = s.analysis
    return (
        f"Paper Fig. 10. Prony-series fit (order n = {a.joint_fit.order}) of the "  # type: ignore[union-attr]
        "frequency-scaled compliance over the log-binned data: (a) storage and (b) loss "
        "part; red: joint fit of both parts, green dashed: the paper's method (separate "
        "fits of the two parts, parameters averaged). Lower panels: relative residuals "
        "(data - model)/|data| in percent."
    )


def _cap_creep(s: SessionData, r: Mapping[str, Any]) -> str:
    a = s.analysis
    return (
        f"Paper Fig. 11. Creep compliance J(t) (Eq. 10) of the {a.fit.method} fit with a "  # type: ignore[union-attr]
        "±2 standard error band (delta method) and the paper-method curve; dotted lines: "
        f"J(0) (instantaneous modulus 1/J(0) = {a.instantaneous_modulus_Pa / 1e3:.4g} kPa) "  # type: ignore[union-attr]
        f"and J(∞) = J0 (relaxed modulus {a.relaxed_modulus_Pa / 1e3:.4g} kPa). "  # type: ignore[union-attr]
        "Grey: times outside 1/(2π f) of the measured band (extrapolation)."
    )


def _cap_rheology(s: SessionData, r: Mapping[str, Any]) -> str:
    a = s.analysis
    return (
        f"Rheology of the {a.fit.method} fit: (a) storage E′ = Re E* and loss E″ = Im E* "  # type: ignore[union-attr]
        "moduli, E*(ω) = 1/J*(ω), over the fitted band on log axes; (c) loss tangent "
        "tan δ = E″/E′; (b) creep compliance J(t) and (d) the relaxation modulus E(t) from "
        "the exact interconversion of the Prony series (E(0) = 1/J(0), E(∞) = 1/J0). "
        "Bands: ±2 standard errors (first-order propagation of the fit covariance)."
    )


SPECS: tuple[FigureSpec, ...] = (
    FigureSpec("tracking.png", "Force tracking", F.fig_tracking, _cap_tracking),
    FigureSpec(
        "iteration_errors.png", "Tracking errors per iteration", F.fig_iteration_errors, _cap_errors
    ),
    FigureSpec(
        "frequency_response.png", "z-axis frequency response", F.fig_frequency_response, _cap_freq
    ),
    FigureSpec(
        "force_spectra.png",
        "Power spectra of desired force, tracked force and error",
        F.fig_force_spectra,
        _cap_psd,
    ),
    FigureSpec(
        "deflections.png",
        "Deflections on soft and hard samples and indentation",
        F.fig_deflections,
        _cap_defl,
    ),
    FigureSpec(
        "input_output_spectra.png",
        "Force and indentation spectra",
        F.fig_input_output_spectra,
        _cap_io,
        needs_runs=False,
    ),
    FigureSpec(
        "compliance.png",
        "Complex compliance, raw and log-binned",
        F.fig_compliance,
        _cap_compl,
        needs_analysis=True,
        needs_runs=False,
    ),
    FigureSpec(
        "prony_fit.png",
        "Prony-series fit",
        F.fig_prony_fit,
        _cap_fit,
        needs_analysis=True,
        needs_runs=False,
    ),
    FigureSpec(
        "creep.png",
        "Creep compliance",
        F.fig_creep,
        _cap_creep,
        needs_analysis=True,
        needs_runs=False,
    ),
    FigureSpec(
        "rheology.png",
        "Dynamic and relaxation moduli",
        F.fig_rheology,
        _cap_rheology,
        needs_analysis=True,
        needs_runs=False,
    ),
)


# --------------------------------------------------------------------------- calibration

CAL_FORCE_CURVE_PNG = "calibration_force_curve.png"
CAL_THERMAL_PNG = "calibration_thermal_psd.png"


def caption_force_curve(rec: CalibrationRecord) -> str:
    c = rec.force_curve
    assert c is not None
    fit = (
        f"{int(c.fitted.sum())} of {c.z_m.size} points (filled) entered the straight-line "
        "fit V = V_free + slope (z − z_c) (weights 1/s.e.²; V_free from the fitted points "
        "and the recorded slope); C_t = 1/slope. Lower panel: residuals of the fitted points."
        if c.fitted.any()
        else "the recorded curve has no fit (the sensitivity fit failed or was not recorded)."
    )
    return (
        f"Sensitivity force curve on the {c.surface or 'unknown'} surface: mean photodiode "
        f"voltage of each ramp point (± standard error of the mean, {c.samples_per_point} "
        f"samples at {c.sample_rate_Hz:g} Hz) against the stage z (larger = closer to the "
        f"tip); {fit}"
    )


def caption_thermal(rec: CalibrationRecord) -> str:
    cp = calibration_psd(rec)
    if cp is None:
        return "Thermal record too short for a PSD."
    if cp.source == "recorded":
        model = (
            "Red: the SHO + white-floor model S(f) = A/((1 − (f/f0)²)² + (f/(f0 Q))²) + B "
            "with the parameters recorded by the live fit (drawn, not refitted; the PSD is "
            "recomputed from the recorded samples with the same Welch settings)"
        )
    elif cp.source == "refit":
        model = (
            "Red: the SHO + white-floor model refitted here "
            "(core.calibration.thermal.fit_sho, maximum "
            "likelihood), because the recorded result has no usable fit parameters"
        )
    else:
        model = f"No model could be fitted ({cp.note})"
    return (
        "Thermal tune: one-sided Welch PSD (Hann, 50 % overlap) of the free lever's "
        f"photodiode record, min/max envelope on the log frequency axis. {model}; shaded: "
        "the fitted band; dotted: f0. K_t = β k_B T / (C_t² ⟨V²⟩), ⟨V²⟩ = π A f0 Q / 2."
    )
