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
from collections.abc import Mapping, Sequence
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib
import numpy as np
import scipy

from .. import __version__
from ..core.identification.spectra import FrequencyResponse
from . import figures as F
from .captions import (
    CAL_FORCE_CURVE_PNG,
    CAL_THERMAL_PNG,
    SPECS,
    caption_force_curve,
    caption_thermal,
)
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


def calibration_figures(rec: CalibrationRecord, out: Path) -> list[FigureEntry]:
    """Write the calibration PNGs that the record has data for; their figure entries."""
    entries = []
    if rec.force_curve is not None:
        _save(F.fig_calibration_force_curve(rec), out / CAL_FORCE_CURVE_PNG)
        entries.append(
            FigureEntry(CAL_FORCE_CURVE_PNG, "Force curve (sensitivity)", caption_force_curve(rec))
        )
    if rec.thermal is not None:
        _save(F.fig_calibration_thermal(rec), out / CAL_THERMAL_PNG)
        entries.append(
            FigureEntry(CAL_THERMAL_PNG, "Thermal PSD (spring constant)", caption_thermal(rec))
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
        out.update(a.to_dict())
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
                }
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
