"""Self-contained HTML report pages (plain HTML + inline CSS, images as relative PNG files).

Every piece of text that comes from data (session ids, paths, parameters, captions) is
escaped; numbers are rendered by :func:`fmt_sci` and also carried at full precision in the
``data-value`` (and ``data-stderr``) attributes of their table cells.
"""

from __future__ import annotations

import html
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .figures import si_prefix

if TYPE_CHECKING:  # pragma: no cover
    from ..core.model.indenter import Indenter
    from ..core.model.prony import PronySeries
    from ..session_data import CalibrationRecord, SessionData

_CSS = """
body { font-family: "DejaVu Sans", Helvetica, Arial, sans-serif; font-size: 14px;
       color: #222; max-width: 1100px; margin: 1.5em auto; padding: 0 1em; line-height: 1.4; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { font-size: 1.25em; border-bottom: 1px solid #ccc; padding-bottom: 0.15em; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.6em 0 1em 0; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #f0f0f0; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
tr.best td { background: #eef6ee; }
.muted { color: #666; }
.warn { background: #fff4e0; border: 1px solid #e0b060; padding: 0.4em 0.8em; }
figure { margin: 1.2em 0 2em 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #ddd; }
figcaption { margin-top: 0.4em; }
code { font-size: 0.95em; }
"""

_MINUS = "\u2212"
#: File names of the cantilever-calibration figures start with this (shown in their section).
CALIBRATION_FIGURE_PREFIX = "calibration_"


@dataclass(frozen=True)
class FigureEntry:
    """One figure of a report: PNG file name (relative), title and caption (plain text)."""

    file: str
    title: str
    caption: str


def esc(x: Any) -> str:
    """HTML-escaped ``str(x)``."""
    return html.escape(str(x), quote=True)


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def fmt_sci(x: float | None, digits: int = 4, sci: bool | None = None) -> str:
    """``x`` with ``digits`` significant digits as HTML: positional for 1e-3 <= |x| < 1e4
    (``sci=None``) or when ``sci`` is False, else ``m × 10<sup>e</sup>``; 'NA' for None or
    non-finite.  Minus signs are U+2212."""
    if x is None or not _finite(x):
        return "NA"
    x = float(x)
    if x == 0.0:
        return "0"
    if sci is None:
        sci = not 1e-3 <= abs(x) < 1e4
    if not sci:
        txt = np.format_float_positional(
            x, precision=digits, unique=False, fractional=False, trim="k"
        ).rstrip(".")
        return txt.replace("-", _MINUS)
    mant, exp = f"{x:.{digits - 1}e}".split("e")
    exp_txt = str(int(exp)).replace("-", _MINUS)
    return f"{mant.replace('-', _MINUS)} × 10<sup>{exp_txt}</sup>"


def fmt_pm(x: float | None, se: float | None, digits: int = 4, sci: bool | None = None) -> str:
    """``x ± se`` (se with 2 significant digits), or just ``x`` without a finite se."""
    if se is None or not _finite(se) or x is None or not _finite(x):
        return fmt_sci(x, digits, sci)
    return f"{fmt_sci(x, digits, sci)} ± {fmt_sci(se, 2, sci)}"


def fmt_quantity(x: float | None, unit: str, digits: int = 4) -> str:
    """``x`` with an engineering prefix on ``unit`` (e.g. 617.3 kPa)."""
    if x is None or not _finite(x):
        return "NA"
    s, p = si_prefix(x)
    return f"{x * s:.{digits}g} {esc(p + unit)}".replace("-", _MINUS)


def num_cell(
    x: float | None,
    se: float | None = None,
    digits: int = 4,
    text: str | None = None,
    sci: bool | None = None,
) -> str:
    """``<td class="num">`` with the formatted value and full-precision data attributes."""
    attrs = ""
    if x is not None and _finite(x):
        attrs += f' data-value="{float(x)!r}"'
    if se is not None and _finite(se):
        attrs += f' data-stderr="{float(se)!r}"'
    body = text if text is not None else fmt_pm(x, se, digits, sci)
    return f'<td class="num"{attrs}>{body}</td>'


def _table(header: Sequence[str], rows: Iterable[str], cls: str = "") -> str:
    head = "".join(f"<th>{h}</th>" for h in header)
    c = f' class="{cls}"' if cls else ""
    return f"<table{c}><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"


def _kv_rows(items: Iterable[tuple[str, str]]) -> list[str]:
    """Rows of (key, value) pairs, both already HTML (escape data-derived text first)."""
    return [f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in items]


def _flatten(d: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.extend(_flatten(v, key + "."))
        else:
            out.append((key, v))
    return out


def _value_text(v: Any) -> str:
    if isinstance(v, bool) or v is None:
        return esc(v)
    if isinstance(v, float):
        return esc(f"{v:.6g}")
    if isinstance(v, (list, tuple)):
        return esc(", ".join(f"{x:.6g}" if isinstance(x, float) else str(x) for x in v))
    return esc(v)


# --------------------------------------------------------------------------- sections


def table_i(session: SessionData, best_iteration: int | None) -> str:
    """Table I: tracking errors per MIIC iteration, AC part first, whole signal beside.

    Columns: iteration, E2 and E∞ of the AC part (relative to z_d - mean(z_d), the figures
    comparable with the paper's Table I), E2 and E∞ of the whole signal (relative to z_d
    with its preload), run recorded.
    """
    rows = []
    for it in session.iterations:
        cls = ' class="best"' if it.iteration == best_iteration else ""
        rows.append(
            f"<tr{cls}><td>{it.iteration}</td>"
            + num_cell(it.e2_ac_percent, digits=4)
            + num_cell(it.einf_ac_percent, digits=4)
            + num_cell(it.e2_percent, digits=4)
            + num_cell(it.einf_percent, digits=4)
            + f"<td>{'yes' if it.run is not None else 'no'}</td></tr>"
        )
    return _table(
        [
            "Iter. No.",
            "E<sub>2</sub> AC part (%)",
            "E<sub>∞</sub> AC part (%)",
            "E<sub>2</sub> whole signal (%)",
            "E<sub>∞</sub> whole signal (%)",
            "run recorded",
        ],
        rows,
        "table-i",
    )


def _param_rows(order: int) -> list[tuple[str, str, str, int | None]]:
    """(label, attribute, unit, index) for J0, J_1..J_n, tau_1..tau_n."""
    rows: list[tuple[str, str, str, int | None]] = [("J<sub>0</sub>", "J", "Pa<sup>−1</sup>", None)]
    rows += [(f"J<sub>{i + 1}</sub>", "J", "Pa<sup>−1</sup>", i) for i in range(order)]
    rows += [(f"τ<sub>{i + 1}</sub>", "tau", "s", i) for i in range(order)]
    return rows


def _series_value(
    s: PronySeries | None, attr: str, i: int | None
) -> tuple[float | None, float | None]:
    if s is None:
        return None, None
    if attr == "J" and i is None:
        return s.J0_per_Pa, s.J0_stderr
    vals = s.J_per_Pa if attr == "J" else s.tau_s
    errs = s.J_stderr if attr == "J" else s.tau_stderr
    if i is None or i >= len(vals):
        return None, None
    return vals[i], (errs[i] if errs is not None and i < len(errs) else None)


def table_ii(analysis: Any) -> str:
    """Table II: real, imaginary, average (paper method) and joint fit, with standard errors."""
    pf = analysis.paper_fit
    cols: list[PronySeries | None] = [
        pf.real if pf is not None else None,
        pf.imag if pf is not None else None,
        pf.average if pf is not None else None,
        analysis.joint_fit.series,
    ]
    b = getattr(analysis, "budget", None)
    n = analysis.joint_fit.order
    rows = []
    for k, (label, attr, unit, i) in enumerate(_param_rows(n)):
        cells = []
        for c in cols:
            v, se = _series_value(c, attr, i)
            cells.append(num_cell(v, se, sci=True))
        if b is not None and b.order == n:
            tot = b.total_stderr[k] if b.total_stderr is not None else None
            cells.append(num_cell(float(b.calibration_stderr[k]), sci=True))
            cells.append(num_cell(tot, sci=True))
        rows.append(f"<tr><th>{label} ({unit})</th>{''.join(cells)}</tr>")
    head = ["Param.", "Real part fit", "Imag. part fit", "Average (paper method)", "Joint fit"]
    if b is not None and b.order == n:
        m = esc(analysis.fit.method)
        head += [f"calibration s.e. ({m} fit)", f"total s.e. ({m} fit)"]
    return _table(head, rows, "table-ii")


def moduli_table(analysis: Any) -> str:
    """Instantaneous 1/J(0) and relaxed 1/J(inf) moduli (fit method, paper average)."""
    pf = analysis.paper_fit
    b = getattr(analysis, "budget", None)
    cal = (
        (b.instantaneous_modulus_calibration_stderr_Pa, b.relaxed_modulus_calibration_stderr_Pa)
        if b is not None
        else (None, None)
    )
    tot = (
        (b.instantaneous_modulus_total_stderr_Pa, b.relaxed_modulus_total_stderr_Pa)
        if b is not None
        else (None, None)
    )
    rows = []
    for k, (name, val, se, pval) in enumerate(
        (
            (
                "instantaneous 1/J(0)",
                analysis.instantaneous_modulus_Pa,
                analysis.instantaneous_modulus_stderr_Pa,
                pf.series.instantaneous_modulus_Pa if pf is not None else None,
            ),
            (
                "relaxed 1/J(∞) = 1/J<sub>0</sub>",
                analysis.relaxed_modulus_Pa,
                analysis.relaxed_modulus_stderr_Pa,
                pf.series.relaxed_modulus_Pa if pf is not None else None,
            ),
        )
    ):
        extra = f"{num_cell(cal[k])}{num_cell(tot[k])}" if b is not None else ""
        rows.append(
            f"<tr><th>{name}</th>{num_cell(val, se)}"
            f"<td>{fmt_quantity(val, 'Pa')}</td>{num_cell(pval)}{extra}</tr>"
        )
    head = [
        "Modulus (Pa)",
        f"{esc(analysis.fit.method)} fit ± statistical s.e.",
        "",
        "paper method (average)",
    ]
    if b is not None:
        head += ["calibration s.e.", "total s.e. (quadrature)"]
    table = _table(head, rows, "moduli")
    if b is not None:
        table += f"<p>{_budget_note(b)}</p>"
    return table


def rheology_table(analysis: Any, n_points: int = 6) -> str:
    """E', E'' (Pa) and tan(delta) ± stderr at log-spaced frequencies of the fitted band, and
    the relaxation modulus's Prony form E(t) = E_inf + sum E_k exp(-t/rho_k)."""
    f = analysis.rheology_frequencies_Hz(n_points)
    dm = analysis.dynamic_moduli(f)

    def se(a: Any, k: int) -> float | None:
        return None if a is None else float(a[k])

    rows = [
        "<tr>"
        + num_cell(float(f[k]), digits=3)
        + num_cell(float(dm.storage_Pa[k]), se(dm.storage_stderr_Pa, k))
        + num_cell(float(dm.loss_Pa[k]), se(dm.loss_stderr_Pa, k))
        + num_cell(float(dm.tan_delta[k]), se(dm.tan_delta_stderr, k))
        + "</tr>"
        for k in range(f.size)
    ]
    out = _table(["f (Hz)", "E′ (Pa)", "E″ (Pa)", "tan δ"], rows)
    rel = analysis.relaxation()
    if rel is not None:
        pr = rel["prony"]
        prow = [f"<tr><th>E<sub>∞</sub></th>{num_cell(pr['E_inf_Pa'])}<td></td></tr>"] + [
            f"<tr><th>E<sub>{k + 1}</sub></th>{num_cell(e)}{num_cell(r)}</tr>"
            for k, (e, r) in enumerate(zip(pr["E_Pa"], pr["rho_s"], strict=True))
        ]
        out += (
            "<p>Relaxation modulus E(t) = E<sub>∞</sub> + Σ E<sub>k</sub> exp(−t/ρ<sub>k</sub>) "
            "by exact interconversion of the Prony series:</p>"
            + _table(["term", "E (Pa)", "ρ (s)"], prow)
        )
    return out


def _budget_note(b: Any) -> str:
    """The calibration part of the budget in words: per source, and what is unknown."""
    parts = []
    for s in b.sources:
        if not s.known:
            continue
        shift = s.modulus_shift_plus
        parts.append(
            f"{esc(s.label)} ± {fmt_sci(s.stderr, 2)}{(' ' + esc(s.unit)) if s.unit else ''}: "
            f"{100 * s.rel_stderr:.3g} %"
            + (f" (exact +1σ: moduli {100 * shift:+.3g} %)" if shift is not None else "")
        )
    text = (
        f"Calibration uncertainty {100 * b.relative_calibration_stderr:.3g} % on every J and "
        "both moduli (taus unaffected)" + (": " + "; ".join(parts) if parts else "") + "."
    )
    if b.unknown:
        text += f" Not included (standard error unknown): {esc(', '.join(b.unknown))}."
    for w in b.warnings:
        text += f" <b>Warning:</b> {esc(w)}."
    return text


def fit_summary(analysis: Any) -> str:
    """Order, criterion, residuals, spectrum points, spikes, weighting."""
    j = analysis.joint_fit
    sp = analysis.spectrum
    crit = ", ".join(f"n={k}: {v:.4g}" for k, v in sorted(j.criterion_values.items()))
    items = [
        ("Prony order n", esc(j.order)),
        ("method of the headline fit", esc(analysis.fit.method)),
        (f"order criterion ({esc(j.criterion)})", esc(crit)),
        ("weighted rms residual (joint)", fmt_sci(j.rms_residual)),
        ("relative rms misfit (joint)", fmt_sci(j.relative_rms)),
        ("weighting", esc(j.extra.get("weighting", ""))),
        ("spectrum points / raw bins", f"{len(sp)} / {sp.bin_freq_Hz.size}"),
        ("fit band", f"{fmt_sci(sp.band_Hz[0])} – {fmt_sci(sp.band_Hz[1])} Hz"),
        ("flagged spikes", esc(sp.n_spikes)),
        ("static offset h<sub>0</sub>", fmt_quantity(analysis.static_offset_m, "m")),
        ("clipped samples", esc(analysis.n_clipped)),
    ]
    j0_dc = getattr(analysis, "J0_dc_per_Pa", None)
    if j0_dc is not None:
        items.append(
            (
                "J<sub>0</sub> from the DC identity mean(h<sup>3/2</sup>) = "
                "C<sub>1</sub> J<sub>0</sub> mean(P) (Pa<sup>−1</sup>)",
                fmt_pm(j0_dc, getattr(analysis, "J0_dc_stderr_per_Pa", None), sci=True)
                + (
                    " (fit conditioned on it)" if getattr(analysis, "dc_constrained", False) else ""
                ),
            )
        )
    return _table(["Quantity", "Value"], _kv_rows(items))


def _indenter_rows(tip: Indenter) -> list[tuple[str, str]]:
    """Rows of the indenter: kind, geometry, Poisson ratio and the Lee-Radok constant."""
    nu = ("Poisson ratio ν", fmt_sci(tip.poisson_ratio))
    if tip.kind == "paraboloid":
        return [
            (
                "indenter",
                "paraboloid (spherical tip, Hertz: h<sup>3/2</sup> = C<sub>1</sub> ∫J dP)",
            ),
            ("tip radius R", fmt_quantity(tip.radius_m, "m")),
            nu,
            ("C<sub>1</sub> = 3(1 − ν²)/(4√R)", f"{fmt_sci(tip.constant)} m<sup>−1/2</sup>"),
        ]
    if tip.kind == "cone":
        return [
            ("indenter", "cone (Sneddon: h<sup>2</sup> = C ∫J dP)"),
            ("half-angle α", f"{fmt_sci(tip.half_angle_deg)} °"),
            nu,
            ("C = π(1 − ν²)/(2 tan α)", fmt_sci(tip.constant)),
        ]
    return [
        ("indenter", "flat punch (h = C ∫J dP)"),
        ("punch radius a", fmt_quantity(tip.punch_radius_m, "m")),
        nu,
        ("C = (1 − ν²)/(2a)", f"{fmt_sci(tip.constant)} m<sup>−1</sup>"),
    ]


def _rig_section(session: SessionData, results: Mapping[str, Any]) -> str:
    cal, tip = session.calibration, session.tip
    n = session.soft_run.force_N.size
    items = [
        (
            "cantilever spring constant K<sub>t</sub>",
            fmt_quantity(cal.spring_constant_N_per_m, "N/m"),
        ),
        ("deflection sensitivity C<sub>t</sub>", fmt_quantity(cal.sensitivity_m_per_V, "m/V")),
        *_indenter_rows(tip),
        ("sample rate", fmt_quantity(session.sample_rate_Hz, "Hz")),
        ("record", f"{n} samples = {fmt_quantity(n / session.sample_rate_Hz, 's')}"),
        ("trajectory cutoff", fmt_quantity(session.cutoff_Hz, "Hz")),
    ]
    z = results.get("z_axis") or {}
    if z:
        items.append(
            ("z-axis low-frequency gain (hard run)", fmt_quantity(z.get("dc_gain_m_per_V"), "m/V"))
        )
        items.append(
            ("z-axis first −3 dB crossing (hard run)", fmt_quantity(z.get("bandwidth_Hz"), "Hz"))
        )
    out = _table(["Quantity", "Value"], _kv_rows(items))
    rig = _flatten(session.rig_parameters or {})
    if rig:
        out += "<h3>Rig parameters (recorded)</h3>" + _table(
            ["Parameter", "Value"],
            [f"<tr><th>{esc(k)}</th><td>{_value_text(v)}</td></tr>" for k, v in rig],
        )
    else:
        out += '<p class="muted">No rig parameters were recorded with this session.</p>'
    return out


def calibration_table(record: CalibrationRecord) -> str:
    """The cantilever calibration: K_t, C_t (± stderr), f0, Q, T, optical-lever factor,
    reduced chi², method, whether it was applied and what the sensor held before."""
    r = record.result
    if r is None:
        return (
            '<p class="warn">The bag has no usable calibration result (the calibration did '
            "not finish, or its result message was unusable: see the load warnings); the "
            "recorded data are shown below.</p>"
        )
    d = record.details
    nom = r.get("nominal") if isinstance(r.get("nominal"), Mapping) else {}

    def row(label: str, key: str, unit: str, se_key: str | None = None, digits: int = 5) -> str:
        x = r.get(key)
        se = r.get(se_key) if se_key else None
        rel = (
            f" ({100 * se / x:.3g} %)" if _finite(x) and _finite(se) and x else ""  # type: ignore[operator]
        )
        human = fmt_quantity(x, unit, digits) if unit else ""
        return f"<tr><th>{label}</th>{num_cell(x, se, digits)}<td>{human}{rel}</td></tr>"

    t_se = d.get("temperature_stderr_K")
    rows = [
        row(
            "spring constant K<sub>t</sub> (N/m)",
            "spring_constant_N_per_m",
            "N/m",
            "spring_constant_N_per_m_stderr",
        ),
        row(
            "sensitivity (InvOLS) C<sub>t</sub> (m/V)",
            "sensitivity_m_per_V",
            "m/V",
            "sensitivity_m_per_V_stderr",
        ),
        row("first resonance f<sub>0</sub> (Hz)", "f0_Hz", "Hz", "f0_Hz_stderr"),
        row("quality factor Q", "Q", "", "Q_stderr", 4),
        f"<tr><th>temperature T (K)</th>"
        f"{num_cell(r.get('temperature_K'), t_se if _finite(t_se) else None)}<td></td></tr>",
        row(
            "optical-lever factor β (K = β k<sub>B</sub>T / "
            "(C<sub>t</sub><sup>2</sup> ⟨V<sup>2</sup>⟩))",
            "optical_lever_factor",
            "",
        ),
        row("thermal fit reduced χ<sup>2</sup>", "thermal_fit_reduced_chi2", "", digits=4),
    ]
    if r.get("sensitivity_points") is not None:
        n = record.force_curve.z_m.size if record.force_curve is not None else None
        rows.append(
            f'<tr><th>force-curve points fitted</th><td class="num">'
            f"{esc(r['sensitivity_points'])}{f' of {n}' if n else ''}</td><td></td></tr>"
        )
    if r.get("sensitivity_r_squared") is not None:
        rows.append(row("contact line R<sup>2</sup>", "sensitivity_r_squared", "", digits=8))
    applied = r.get("applied")
    applied_txt = {True: "yes", False: "no"}.get(applied, "unknown")  # type: ignore[arg-type]
    before = []
    if _finite(nom.get("spring_constant_N_per_m")):
        before.append(f"K<sub>t</sub> = {fmt_quantity(nom['spring_constant_N_per_m'], 'N/m')}")
    if _finite(nom.get("sensitivity_m_per_V")):
        before.append(f"C<sub>t</sub> = {fmt_quantity(nom['sensitivity_m_per_V'], 'm/V')}")
    rows.append(
        f"<tr><th>applied to the deflection sensor</th><td>{applied_txt}</td>"
        f"<td>{'the sensor held ' + ', '.join(before) + ' before' if before else ''}</td></tr>"
    )
    rows.append(
        f'<tr><th>method</th><td colspan="2"><code>{esc(r.get("method", ""))}</code>'
        f" (force curve <code>{esc(r.get('force_curve_id', ''))}</code>, thermal record "
        f"<code>{esc(r.get('thermal_record_id', ''))}</code>)</td></tr>"
    )
    return _table(["Quantity", "Value ± s.e.", ""], rows, "cantilever-calibration")


def calibration_section(record: CalibrationRecord, figures: Sequence[FigureEntry]) -> str:
    """``<h2>Cantilever calibration</h2>``: the table and the force-curve / PSD figures."""
    figs = "".join(
        f'<figure id="fig-cal-{k}"><img src="{esc(f.file)}" alt="{esc(f.title)}">'
        f"<figcaption><b>Calibration figure ({k}). {esc(f.title)}.</b> {esc(f.caption)}"
        "</figcaption></figure>"
        for k, f in zip("abcdefgh", figures, strict=False)
    )
    return (
        '<h2 id="cantilever-calibration">Cantilever calibration</h2>'
        "<p>Sensitivity (InvOLS) C<sub>t</sub> from a force curve on the hard reference, "
        "spring constant K<sub>t</sub> from a thermal tune of the free lever "
        "(Hutter &amp; Bechhoefer 1993, Butt &amp; Jaschke factor β).</p>"
        + calibration_table(record)
        + figs
    )


def _versions_section(versions: Mapping[str, Any]) -> str:
    parts = []
    for title, key in (
        ("recorded with the session", "session"),
        ("used to build this report", "report"),
    ):
        d = _flatten(versions.get(key) or {})
        if d:
            parts.append(
                f"<h3>Software {esc(title)}</h3>"
                + _table(
                    ["Package", "Version"],
                    [f"<tr><th>{esc(k)}</th><td>{_value_text(v)}</td></tr>" for k, v in d],
                )
            )
        else:
            parts.append(f'<p class="muted">No software versions {esc(title)}.</p>')
    return "".join(parts)


def _figures_section(figures: Sequence[FigureEntry]) -> str:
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


def _page(title: str, body: str) -> str:
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{esc(title)}</title><style>{_CSS}</style></head>"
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
    body.append(_table(["", ""], _kv_rows(head), "meta"))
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
    body.append("<h2>Calibration and rig</h2>" + _rig_section(session, results))
    body.append("<h2>Figures</h2>" + _figures_section([f for f in figures if f not in cal_figs]))
    body.append(
        "<h2>Software versions</h2>" + _versions_section(results.get("software_versions") or {})
    )
    body.append(
        '<p class="muted">All numbers of this page are in <code>results.json</code> next to it.</p>'
    )
    return _page(f"NBVS report {session.session_id}", "".join(body))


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
        _table(["", ""], _kv_rows(head), "meta"),
        '<p class="muted">A calibration-only session (<code>nbvs calibrate</code>): no MIIC '
        "runs, so no tracking, compliance or moduli.</p>",
        calibration_section(record, figures),
    ]
    rig = _flatten(rig_parameters or {})
    if rig:
        body.append(
            "<h2>Rig parameters (recorded)</h2>"
            + _table(
                ["Parameter", "Value"],
                [f"<tr><th>{esc(k)}</th><td>{_value_text(v)}</td></tr>" for k, v in rig],
            )
        )
    body.append(
        "<h2>Software versions</h2>" + _versions_section(results.get("software_versions") or {})
    )
    body.append(
        '<p class="muted">All numbers of this page are in <code>results.json</code> next to it.</p>'
    )
    return _page(f"NBVS calibration report {session_id}", "".join(body))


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
    table = _table(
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
        + _figures_section(figures)
        + "<h2>Software versions</h2>"
        + _versions_section(results.get("software_versions") or {})
    )
    return _page("NBVS comparison", body)
