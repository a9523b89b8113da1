"""The text ``nbvs analyze`` prints: Table II (the Prony series with standard errors), both
moduli with their statistical and calibration errors, the uncertainty budget and warnings."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from ..core.identification.analysis import AnalysisResult


def _fmt(v: float | None) -> str:
    return "NA" if v is None or not np.isfinite(v) else f"{v:.4g}"


def format_table(result: AnalysisResult) -> str:
    """Table II-style text: parameter, value, stderr, then the paper-method columns."""
    s = result.fit.series
    j = result.joint_fit
    paper = result.paper_fit
    # The paper method's three columns (real part, imaginary part, average), when fitted.
    cols = (
        (paper.real, paper.imag, paper.average)
        if paper is not None and paper.real and paper.imag and paper.average
        else None
    )
    lines = [
        f"Prony series, order {result.fit.order} "
        f"({'given' if len(j.criterion_values) == 1 else 'chosen by BIC'}), "
        f"method {result.fit.method}"
    ]
    b = result.budget
    cal_sd = b.split(b.calibration_stderr) if b is not None else None
    tot_sd = b.split(b.total_stderr) if b is not None else None

    def extra(key: str, i: int | None) -> str:
        if cal_sd is None or tot_sd is None:
            return ""
        c, t = cal_sd[key], tot_sd[key]
        if i is not None:
            c = c[i] if c is not None else None
            t = t[i] if t is not None else None
        return f"{_fmt(c):>12}{_fmt(t):>12}"

    head = f"{'param':<14}{'value':>12}{'stderr':>12}"
    if b is not None:
        head += f"{'cal. s.e.':>12}{'total s.e.':>12}"
    if cols is not None:
        head += f"  |{'Real Part':>12}{'Imag. Part':>12}{'Average':>12}"
    lines.append(head)
    lines.append("-" * len(head))
    rows = [
        (
            "J0 (1/Pa)",
            s.J0_per_Pa,
            s.J0_stderr,
            *((cols[0].J0_per_Pa, None, cols[2].J0_per_Pa) if cols else ()),
        )
    ]
    for i in range(s.order):
        rows.append(
            (
                f"J{i + 1} (1/Pa)",
                s.J_per_Pa[i],
                (s.J_stderr or [None] * s.order)[i],
                *(tuple(c.J_per_Pa[i] for c in cols) if cols else ()),
            )
        )
    for i in range(s.order):
        rows.append(
            (
                f"tau{i + 1} (s)",
                s.tau_s[i],
                (s.tau_stderr or [None] * s.order)[i],
                *(tuple(c.tau_s[i] for c in cols) if cols else ()),
            )
        )
    keys = (
        [("J0", None)] + [("J", i) for i in range(s.order)] + [("tau", i) for i in range(s.order)]
    )
    for r, (key, idx) in zip(rows, keys, strict=True):
        line = f"{r[0]:<14}{_fmt(r[1]):>12}{_fmt(r[2]):>12}" + extra(key, idx)
        if cols is not None:
            line += f"  |{_fmt(r[3]):>12}{_fmt(r[4]):>12}{_fmt(r[5]):>12}"
        lines.append(line)
    e0, e0s = result.instantaneous_modulus_Pa, result.instantaneous_modulus_stderr_Pa
    ei, eis = result.relaxed_modulus_Pa, result.relaxed_modulus_stderr_Pa
    lines.append("")
    lines.append(
        f"instantaneous modulus 1/J(0):   {e0 / 1e6:.4g} MPa"
        + (f" +- {e0s / 1e6:.2g}" if e0s is not None else "")
    )
    lines.append(
        f"relaxed modulus 1/J(inf):       {ei / 1e6:.4g} MPa"
        + (f" +- {eis / 1e6:.2g}" if eis is not None else "")
    )
    if b is not None:
        lines.append(_budget_line(b))
    if result.J0_dc_per_Pa is not None:
        lines.append(
            f"J0 from the DC identity:        {_fmt(result.J0_dc_per_Pa)} +- "
            f"{_fmt(result.J0_dc_stderr_per_Pa)} 1/Pa"
            + (" (fit conditioned on it)" if result.dc_constrained else "")
        )
    lines.append(f"indenter: {result.indenter.describe()}")
    sp = result.spectrum
    lines.append(
        f"spectrum: {len(sp)} points, {sp.band_Hz[0]:.3g}-{sp.band_Hz[1]:.4g} Hz, "
        f"{sp.n_spikes} spikes down-weighted; weighted rms residual "
        f"{result.fit.rms_residual:.3g}"
    )
    if result.static is not None:
        lines.append(
            f"static indentation (self-consistent): {result.static_offset_m:.4g} m "
            f"in {result.static.n_iterations} iterations"
        )
    for w in result.warnings:
        lines.append(f"warning: {w}")
    return "\n".join(lines)


def _budget_line(b) -> str:
    """One line: moduli statistical / calibration / total stderr and the unknown sources."""
    e0s, eis = b.instantaneous_modulus_stderr_Pa, b.relaxed_modulus_stderr_Pa
    e0t, eit = b.instantaneous_modulus_total_stderr_Pa, b.relaxed_modulus_total_stderr_Pa
    text = (
        f"uncertainty (MPa, stat / calibration / total): E(0) {_fmt(mpa(e0s))} / "
        f"{_fmt(mpa(b.instantaneous_modulus_calibration_stderr_Pa))} / {_fmt(mpa(e0t))}, "
        f"E(inf) {_fmt(mpa(eis))} / {_fmt(mpa(b.relaxed_modulus_calibration_stderr_Pa))} / "
        f"{_fmt(mpa(eit))}; calibration {100 * b.relative_calibration_stderr:.3g} % on every J"
    )
    if b.unknown:
        text += f" (not included, stderr unknown: {', '.join(b.unknown)})"
    for w in b.warnings:
        text += f"\nwarning: {w}"
    return text


def mpa(v: float | None) -> float | None:
    return None if v is None else v / 1e6
