"""Self-contained HTML report pages (plain HTML + inline CSS, images as relative PNG files).

Every piece of text that comes from data (session ids, paths, parameters, captions) is
escaped; numbers are rendered by :func:`fmt_sci` and also carried at full precision in the
``data-value`` (and ``data-stderr``) attributes of their table cells.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from .html_format import (
    CALIBRATION_FIGURE_PREFIX,
    CSS,
    FigureEntry,
    esc,
    flatten,
    html_table,
    kv_rows,
    num_cell,
    value_text,
)
from .tables import (
    calibration_section,
    fit_summary,
    moduli_table,
    rheology_table,
    rig_section,
    table_i,
    table_ii,
    versions_section,
)

if TYPE_CHECKING:  # pragma: no cover
    from ..session_data import CalibrationRecord, SessionData


def figures_section(figures: Sequence[FigureEntry]) -> str:
    out = []
    for k, f in enumerate(figures, 1):
        out.append(
            f'<figure id="fig-{k}"><img src="{esc(f.file)}" alt="{esc(f.title)}">'
            f"<figcaption><b>Figure {k}. {esc(f.title)}.</b> {esc(f.caption)}</figcaption>"
            "</figure>"
        )
    return "".join(out)


def warnings_box(warnings: Sequence[Any]) -> str:
    """The box of validity warnings shown at the top of the report.

    Parameters
    ----------
    warnings : sequence of AnalysisWarning
        Objects with ``code`` and ``message`` (see :mod:`nbvs_ros.core.identification.validity`).

    Returns
    -------
    str
        ``<div class="warn" id="warnings">`` with one item per warning (code, message).
    """
    items = "".join(
        f"<li><code>{esc(getattr(w, 'code', ''))}</code> {esc(getattr(w, 'message', w))}</li>"
        for w in warnings
    )
    return (
        f'<div class="warn" id="warnings"><b>Validity warnings ({len(warnings)})</b>: '
        "check these before trusting the moduli below (codes: see README, "
        f"&ldquo;Validity of the results&rdquo;)<ul>{items}</ul></div>"
    )


def page(title: str, body: str) -> str:
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{esc(title)}</title><style>{CSS}</style></head>"
        f"<body>{body}</body></html>\n"
    )


def render_report(
    session: SessionData, results: Mapping[str, Any], figures: Sequence[FigureEntry]
) -> str:
    """The full report page of one session."""
    a = session.analysis
    best = results.get("best_iteration")
    head = [
        ("session id", f"<code>{esc(session.session_id)}</code>"),
        (
            "bag",
            f"<code>{esc(session.bag_path)}</code>"
            if session.bag_path
            else '<span class="muted">none (not recorded from a bag)</span>',
        ),
        ("generated (UTC)", esc(results.get("generated_utc", ""))),
    ]
    body = [f"<h1>NBVS report: {esc(session.session_id)}</h1>"]
    if a is not None and a.warnings:
        body.append(warnings_box(a.warnings))
    body.append(html_table(["", ""], kv_rows(head), "meta"))
    if a is None:
        body.append(
            '<p class="warn">This session has no analysis result: only the '
            "measurement figures are shown.</p>"
        )
    else:
        body.append("<h2>Moduli</h2>" + moduli_table(a))
    if not session.has_runs:
        body.append(
            "<h2>Table I: tracking performance of MIIC</h2><p>Not available: this "
            "report is of a force/indentation record without the MIIC runs (CSV "
            "input); tracking and z-axis figures are left out.</p>"
        )
    else:
        body.append(
            "<h2>Table I: tracking performance of MIIC</h2>"
            "<p>AC part (the figures comparable with the paper's Table I, and the ones "
            "the learner stops on): E<sub>2</sub> = ‖z − z<sub>d</sub>‖<sub>2</sub>/‖"
            "z<sub>d</sub> − mean(z<sub>d</sub>)‖<sub>2</sub>, E<sub>∞</sub> = ‖z − "
            "z<sub>d</sub>‖<sub>∞</sub>/‖z<sub>d</sub> − mean(z<sub>d</sub>)‖<sub>∞</sub>. "
            "Whole signal: the same numerators over the norms of z<sub>d</sub> itself, "
            "which carries the preload (diluted, ~6x for 0.5 nN rms on 3 nN)."
            + (
                f" Highlighted: iteration {esc(best)}, shown in the tracking figures."
                if best is not None
                else ""
            )
            + "</p>"
            + table_i(session, best)
        )
    if a is not None:
        body.append(
            "<h2>Table II: Prony-series parameters</h2>"
            "<p>Values ± standard errors. Real/imaginary part fits and their average "
            "follow the paper's procedure (J<sub>0</sub> is not identifiable from the "
            "imaginary part: NA); the joint fit fits both parts together.</p>" + table_ii(a)
        )
        body.append("<h2>Fit summary</h2>" + fit_summary(a))
        body.append(
            "<h2>Rheology</h2><p>Complex modulus E* = 1/J* of the fitted series: storage "
            "E′ = Re E*, loss E″ = Im E*, loss tangent tan δ = E″/E′ (± first-order standard "
            "errors).</p>" + rheology_table(a)
        )
    cal_figs = [f for f in figures if f.file.startswith(CALIBRATION_FIGURE_PREFIX)]
    if session.calibration_record is not None:
        body.append(calibration_section(session.calibration_record, cal_figs))
    body.append("<h2>Calibration and rig</h2>" + rig_section(session, results))
    body.append("<h2>Figures</h2>" + figures_section([f for f in figures if f not in cal_figs]))
    body.append(
        "<h2>Software versions</h2>" + versions_section(results.get("software_versions") or {})
    )
    body.append(
        '<p class="muted">All numbers of this page are in <code>results.json</code> next to it.</p>'
    )
    return page(f"NBVS report {session.session_id}", "".join(body))


def render_calibration_report(
    session_id: str,
    record: CalibrationRecord,
    results: Mapping[str, Any],
    figures: Sequence[FigureEntry],
    bag_path: str = "",
    rig_parameters: Mapping[str, Any] | None = None,
) -> str:
    """The report page of a calibration-only bag (``nbvs calibrate``): just that section."""
    head = [
        ("session id", f"<code>{esc(session_id)}</code>"),
        (
            "bag",
            f"<code>{esc(bag_path)}</code>"
            if bag_path
            else '<span class="muted">none (not recorded from a bag)</span>',
        ),
        ("generated (UTC)", esc(results.get("generated_utc", ""))),
    ]
    body = [
        f"<h1>NBVS calibration report: {esc(session_id)}</h1>",
        html_table(["", ""], kv_rows(head), "meta"),
        '<p class="muted">A calibration-only session (<code>nbvs calibrate</code>): no MIIC '
        "runs, so no tracking, compliance or moduli.</p>",
        calibration_section(record, figures),
    ]
    rig = flatten(rig_parameters or {})
    if rig:
        body.append(
            "<h2>Rig parameters (recorded)</h2>"
            + html_table(
                ["Parameter", "Value"],
                [f"<tr><th>{esc(k)}</th><td>{value_text(v)}</td></tr>" for k, v in rig],
            )
        )
    body.append(
        "<h2>Software versions</h2>" + versions_section(results.get("software_versions") or {})
    )
    body.append(
        '<p class="muted">All numbers of this page are in <code>results.json</code> next to it.</p>'
    )
    return page(f"NBVS calibration report {session_id}", "".join(body))


def render_comparison(
    sessions: Sequence[SessionData], results: Mapping[str, Any], figures: Sequence[FigureEntry]
) -> str:
    """Comparison page of several sessions: summary table and overlay figures."""
    rows = []
    for s in sessions:
        a = s.analysis
        if a is None:
            rows.append(
                f"<tr><td><code>{esc(s.session_id)}</code></td>"
                f"<td><code>{esc(s.bag_path)}</code></td>"
                '<td colspan="5" class="muted">no analysis</td></tr>'
            )
            continue
        rows.append(
            f"<tr><td><code>{esc(s.session_id)}</code></td>"
            f"<td><code>{esc(s.bag_path)}</code></td><td>{a.fit.order}</td>"
            + num_cell(a.fit.series.J0_per_Pa, a.fit.series.J0_stderr)
            + num_cell(a.instantaneous_modulus_Pa, a.instantaneous_modulus_stderr_Pa)
            + num_cell(a.relaxed_modulus_Pa, a.relaxed_modulus_stderr_Pa)
            + num_cell(a.fit.relative_rms)
            + "</tr>"
        )
    table = html_table(
        [
            "session",
            "bag",
            "order",
            "J<sub>0</sub> (Pa<sup>−1</sup>)",
            "1/J(0) (Pa)",
            "1/J(∞) (Pa)",
            "relative rms misfit",
        ],
        rows,
        "compare",
    )
    body = (
        f"<h1>NBVS comparison of {len(sessions)} sessions</h1>"
        f"<p>generated (UTC) {esc(results.get('generated_utc', ''))}</p>"
        "<h2>Summary</h2>"
        + table
        + "<h2>Figures</h2>"
        + figures_section(figures)
        + "<h2>Software versions</h2>"
        + versions_section(results.get("software_versions") or {})
    )
    return page("NBVS comparison", body)
