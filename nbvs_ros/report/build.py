"""Write a report folder: report.html, one PNG per figure and results.json.

``build_report(session, out_dir)`` for one session, ``build_comparison(sessions, out_dir)`` for
``nbvs report A B ...``.  The HTML references the PNGs by relative file name, so the folder can
be moved or opened offline as a whole.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import platform
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, is_dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.identification.spectra import FrequencyResponse
from . import figures as F
from .data import calibration_psd, select_iteration, session_frequency_response
from .html import FigureEntry, render_calibration_report, render_comparison, render_report

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from ..session_data import CalibrationRecord, SessionData

#: PNG resolution (the figures are 7-9 in wide: 770-990 px).
DPI = 110
REPORT_HTML = "report.html"
RESULTS_JSON = "results.json"
SCHEMA = "nbvs_report/1"


@dataclass(frozen=True)
class _Spec:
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


SPECS: tuple[_Spec, ...] = (
    _Spec("tracking.png", "Force tracking", F.fig_tracking, _cap_tracking),
    _Spec(
        "iteration_errors.png", "Tracking errors per iteration", F.fig_iteration_errors, _cap_errors
    ),
    _Spec(
        "frequency_response.png", "z-axis frequency response", F.fig_frequency_response, _cap_freq
    ),
    _Spec(
        "force_spectra.png",
        "Power spectra of desired force, tracked force and error",
        F.fig_force_spectra,
        _cap_psd,
    ),
    _Spec(
        "deflections.png",
        "Deflections on soft and hard samples and indentation",
        F.fig_deflections,
        _cap_defl,
    ),
    _Spec(
        "input_output_spectra.png",
        "Force and indentation spectra",
        F.fig_input_output_spectra,
        _cap_io,
        needs_runs=False,
    ),
    _Spec(
        "compliance.png",
        "Complex compliance, raw and log-binned",
        F.fig_compliance,
        _cap_compl,
        needs_analysis=True,
        needs_runs=False,
    ),
    _Spec(
        "prony_fit.png",
        "Prony-series fit",
        F.fig_prony_fit,
        _cap_fit,
        needs_analysis=True,
        needs_runs=False,
    ),
    _Spec(
        "creep.png",
        "Creep compliance",
        F.fig_creep,
        _cap_creep,
        needs_analysis=True,
        needs_runs=False,
    ),
    _Spec(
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


def _cap_cal_curve(rec: CalibrationRecord) -> str:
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


def _cap_cal_thermal(rec: CalibrationRecord) -> str:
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


def calibration_figures(rec: CalibrationRecord, out: Path) -> list[FigureEntry]:
    """Write the calibration PNGs that the record has data for; their figure entries."""
    entries = []
    if rec.force_curve is not None:
        _save(F.fig_calibration_force_curve(rec), out / CAL_FORCE_CURVE_PNG)
        entries.append(
            FigureEntry(CAL_FORCE_CURVE_PNG, "Force curve (sensitivity)", _cap_cal_curve(rec))
        )
    if rec.thermal is not None:
        _save(F.fig_calibration_thermal(rec), out / CAL_THERMAL_PNG)
        entries.append(
            FigureEntry(CAL_THERMAL_PNG, "Thermal PSD (spring constant)", _cap_cal_thermal(rec))
        )
    return entries


def calibration_results(rec: CalibrationRecord) -> dict[str, Any]:
    """``results.json``'s ``cantilever_calibration`` block: the recorded result (SI keys of
    the session JSON's ``calibration`` block) and which PSD model the report draws."""
    cp = calibration_psd(rec) if rec.thermal is not None else None
    return jsonable(
        {
            **(rec.result or {}),
            "has_result": rec.result is not None,
            "has_force_curve": rec.force_curve is not None,
            "has_thermal_record": rec.thermal is not None,
            "thermal_psd_model": cp.source if cp is not None else None,
        }
    )


# --------------------------------------------------------------------------- JSON


def jsonable(x: Any) -> Any:
    """Plain JSON types: numpy scalars/arrays converted, dataclasses as dicts, NaN/inf -> None."""
    if isinstance(x, Mapping):
        return {str(k): jsonable(v) for k, v in x.items()}
    if is_dataclass(x) and not isinstance(x, type):
        return jsonable(asdict(x))
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return [jsonable(v) for v in x.tolist()]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, complex):
        return {"re": jsonable(x.real), "im": jsonable(x.imag)}
    if x is None or isinstance(x, str):
        return x
    return str(x)


def software_versions() -> dict[str, str]:
    """Versions of the packages used to build the report."""
    import matplotlib
    import scipy

    from .. import __version__

    return {
        "nbvs_ros": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "matplotlib": matplotlib.__version__,
    }


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def session_results(
    session: SessionData, fr: FrequencyResponse | None = None, figures: Sequence[FigureEntry] = ()
) -> dict[str, Any]:
    """All numbers of one report (the ``results.json`` layout).

    Top level: the analysis summary of :meth:`AnalysisResult.to_dict` (order, method, prony,
    joint, paper, moduli, ...) when there is an analysis, plus the session's identity, Table I,
    the z-axis response, calibration, rig parameters, software versions and the figure list.
    """
    a = session.analysis
    out: dict[str, Any] = {"schema": SCHEMA}
    if a is not None:
        out.update(a.to_dict())  # type: ignore[attr-defined]
    best = select_iteration(session)
    n = int(session.soft_run.force_N.size)
    out.update(
        {
            "session_id": session.session_id,
            "bag_path": session.bag_path,
            "generated_utc": _now(),
            "has_analysis": a is not None,
            "record": {
                "sample_rate_Hz": session.sample_rate_Hz,
                "cutoff_Hz": session.cutoff_Hz,
                "n_samples": n,
                "duration_s": n / session.sample_rate_Hz,
            },
            "table_I": [
                {
                    "iteration": it.iteration,
                    "e2_percent": it.e2_percent,
                    "einf_percent": it.einf_percent,
                    "e2_ac_percent": it.e2_ac_percent,
                    "einf_ac_percent": it.einf_ac_percent,
                    "has_run": it.run is not None,
                }
                for it in session.iterations
            ],
            "best_iteration": best.iteration if best is not None else None,
            "calibration": {
                "spring_constant_N_per_m": session.calibration.spring_constant_N_per_m,
                "sensitivity_m_per_V": session.calibration.sensitivity_m_per_V,
            },
            "tip": _tip_record(session),
            "rig_parameters": session.rig_parameters,
            "software_versions": {
                "session": session.software_versions,
                "report": software_versions(),
            },
            "figures": [{"file": f.file, "title": f.title, "caption": f.caption} for f in figures],
        }
    )
    if session.calibration_record is not None:
        out["cantilever_calibration"] = calibration_results(session.calibration_record)
    if fr is not None:
        out["z_axis"] = {
            "dc_gain_m_per_V": fr.dc_gain,
            "bandwidth_Hz": fr.bandwidth_Hz,
            "welch_nperseg": fr.nperseg,
            "source": "H1 of hard_run.drive_V -> hard_run.deflection_m",
        }
    return jsonable(out)


def _tip_record(session: SessionData) -> dict[str, Any]:
    """The indenter (kind, its parameters, exponent m, constant C); the sphere keeps C1."""
    tip = session.tip
    out = tip.to_dict()
    if tip.kind == "paraboloid":
        out["C1_per_sqrt_m"] = tip.constant
    return out


def _write_json(path: Path, data: Mapping[str, Any]) -> None:
    path.write_text(
        json.dumps(data, indent=2, allow_nan=False, ensure_ascii=False) + "\n", encoding="utf-8"
    )


def _save(fig: Figure, path: Path) -> None:
    fig.savefig(path, dpi=DPI, metadata={"Software": None})
    fig.clear()


# --------------------------------------------------------------------------- builders


def build_report(session: SessionData, out_dir: str | Path) -> Path:
    """Write ``report.html``, the figure PNGs and ``results.json`` into ``out_dir``.

    Analysis figures and tables are left out when ``session.analysis`` is None.  Returns the
    path of ``report.html``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fr = session_frequency_response(session) if session.has_runs else None
    entries: list[FigureEntry] = []
    partial = {"z_axis": {"bandwidth_Hz": fr.bandwidth_Hz if fr is not None else None}}
    for spec in SPECS:
        if spec.needs_analysis and session.analysis is None:
            continue
        if spec.needs_runs and not session.has_runs:
            continue
        _save(spec.make(session), out / spec.file)
        entries.append(FigureEntry(spec.file, spec.title, spec.caption(session, partial)))
    if session.calibration_record is not None:
        entries += calibration_figures(session.calibration_record, out)
    results = session_results(session, fr, entries)
    _write_json(out / RESULTS_JSON, results)
    page = out / REPORT_HTML
    page.write_text(render_report(session, results, entries), encoding="utf-8")
    return page


def build_calibration_report(
    session_id: str,
    record: CalibrationRecord,
    out_dir: str | Path,
    *,
    bag_path: str = "",
    rig_parameters: Mapping[str, Any] | None = None,
    session_versions: Mapping[str, Any] | None = None,
) -> Path:
    """The report of a calibration-only session: the calibration section, its PNGs and
    ``results.json`` (``kind: calibration``).  Returns the path of ``report.html``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    entries = calibration_figures(record, out)
    results = jsonable(
        {
            "schema": SCHEMA,
            "kind": "calibration",
            "session_id": session_id,
            "bag_path": bag_path,
            "generated_utc": _now(),
            "has_analysis": False,
            "cantilever_calibration": calibration_results(record),
            "rig_parameters": dict(rig_parameters or {}),
            "software_versions": {
                "session": dict(session_versions or {}),
                "report": software_versions(),
            },
            "figures": [{"file": f.file, "title": f.title, "caption": f.caption} for f in entries],
        }
    )
    _write_json(out / RESULTS_JSON, results)
    page = out / REPORT_HTML
    page.write_text(
        render_calibration_report(session_id, record, results, entries, bag_path, rig_parameters),
        encoding="utf-8",
    )
    return page


def build_comparison(sessions: Sequence[SessionData], out_dir: str | Path) -> Path:
    """Comparison folder of several sessions: overlay figures, summary table, results.json.

    Sessions without an analysis are listed but left out of the overlays.  Returns the path of
    ``report.html``.
    """
    if not sessions:
        raise ValueError("build_comparison needs at least one session")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    analysed = [s for s in sessions if s.analysis is not None]
    entries: list[FigureEntry] = []
    if analysed:
        ids = ", ".join(s.session_id for s in analysed)
        _save(F.fig_compare_compliance(analysed), out / "compare_compliance.png")
        entries.append(
            FigureEntry(
                "compare_compliance.png",
                "Complex compliance of all sessions",
                f"Storage J'(ω) = Re and loss J''(ω) = -Im of jωJ(jω), log-binned data with ±1 "
                f"standard error and each session's headline Prony fit; sessions: {ids}.",
            )
        )
        _save(F.fig_compare_creep(analysed), out / "compare_creep.png")
        entries.append(
            FigureEntry(
                "compare_creep.png",
                "Creep compliance of all sessions",
                f"Creep compliance J(t) (Eq. 10) of each session's headline fit; sessions: {ids}.",
            )
        )
    results = jsonable(
        {
            "schema": SCHEMA,
            "generated_utc": _now(),
            "sessions": [
                {
                    "session_id": s.session_id,
                    "bag_path": s.bag_path,
                    **(s.analysis.to_dict() if s.analysis is not None else {}),
                }  # type: ignore[attr-defined]
                for s in sessions
            ],
            "software_versions": {"report": software_versions()},
            "figures": [{"file": f.file, "title": f.title, "caption": f.caption} for f in entries],
        }
    )
    _write_json(out / RESULTS_JSON, results)
    page = out / REPORT_HTML
    page.write_text(render_comparison(sessions, results, entries), encoding="utf-8")
    return page
