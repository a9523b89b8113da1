"""The report's tables: Table I (tracking errors), Table II (the Prony series), the moduli,
rheology and fit summaries, the rig, calibration and software versions."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from .html_format import (
    FigureEntry,
    esc,
    flatten,
    fmt_pm,
    fmt_quantity,
    fmt_sci,
    html_table,
    is_finite,
    kv_rows,
    num_cell,
    value_text,
)

if TYPE_CHECKING:  # pragma: no cover
    from ..core.model.indenter import Indenter
    from ..core.model.prony import PronySeries
    from ..session_data import CalibrationRecord, SessionData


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
    return html_table(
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
    return html_table(head, rows, "table-ii")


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
    table = html_table(head, rows, "moduli")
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
    out = html_table(["f (Hz)", "E′ (Pa)", "E″ (Pa)", "tan δ"], rows)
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
            + html_table(["term", "E (Pa)", "ρ (s)"], prow)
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
    return html_table(["Quantity", "Value"], kv_rows(items))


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


def rig_section(session: SessionData, results: Mapping[str, Any]) -> str:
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
    out = html_table(["Quantity", "Value"], kv_rows(items))
    rig = flatten(session.rig_parameters or {})
    if rig:
        out += "<h3>Rig parameters (recorded)</h3>" + html_table(
            ["Parameter", "Value"],
            [f"<tr><th>{esc(k)}</th><td>{value_text(v)}</td></tr>" for k, v in rig],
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
    nominal = r.get("nominal")
    nom: Mapping[str, Any] = nominal if isinstance(nominal, Mapping) else {}

    def row(label: str, key: str, unit: str, se_key: str | None = None, digits: int = 5) -> str:
        x = r.get(key)
        se = r.get(se_key) if se_key else None
        rel = (
            f" ({100 * se / x:.3g} %)" if is_finite(x) and is_finite(se) and x else ""  # type: ignore[operator]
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
        f"{num_cell(r.get('temperature_K'), t_se if is_finite(t_se) else None)}<td></td></tr>",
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
    if is_finite(nom.get("spring_constant_N_per_m")):
        before.append(f"K<sub>t</sub> = {fmt_quantity(nom['spring_constant_N_per_m'], 'N/m')}")
    if is_finite(nom.get("sensitivity_m_per_V")):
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
    return html_table(["Quantity", "Value ± s.e.", ""], rows, "cantilever-calibration")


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


def versions_section(versions: Mapping[str, Any]) -> str:
    parts = []
    for title, key in (
        ("recorded with the session", "session"),
        ("used to build this report", "report"),
    ):
        d = flatten(versions.get(key) or {})
        if d:
            parts.append(
                f"<h3>Software {esc(title)}</h3>"
                + html_table(
                    ["Package", "Version"],
                    [f"<tr><th>{esc(k)}</th><td>{value_text(v)}</td></tr>" for k, v in d],
                )
            )
        else:
            parts.append(f'<p class="muted">No software versions {esc(title)}.</p>')
    return "".join(parts)
