"""Figures of the material (paper Fig. 9-11): the complex compliance, the Prony fit, the
creep compliance with both moduli, and the rheology (E', E'', tan(delta), E(t))."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import ArrayLike, NDArray

from ...core.model.prony import creep_band
from .style import (
    C_BINNED,
    C_JOINT,
    C_MEASURED,
    C_PAPER,
    C_RAW,
    C_SPIKE,
    inverse_prefix,
    label_axes,
    new_figure,
    panel_letter,
    si_prefix,
    styled,
)

if TYPE_CHECKING:  # pragma: no cover
    from ...core.identification.analysis import AnalysisResult
    from ...core.model.prony import PronySeries
    from ...session_data import SessionData


def compliance_parts(v: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(storage J' = Re, loss J'' = -Im) of jw J(jw)."""
    c = np.asarray(v, dtype=complex)
    return c.real, -c.imag


PART_LABEL = ("storage J′(ω) = Re[jωJ(jω)]", "loss J″(ω) = −Im[jωJ(jω)]")


def session_analysis(session: SessionData) -> AnalysisResult:
    if session.analysis is None:
        raise ValueError(f"session {session.session_id!r} has no analysis result")
    return session.analysis


def _robust_limits(
    values: Sequence[NDArray[np.float64]], core: NDArray[np.float64], q: float = 1.0
) -> tuple[float, float]:
    """Limits covering ``core`` fully and the central (100 - 2q) % of ``values``."""
    allv = np.concatenate([np.asarray(v, float) for v in values])
    allv = allv[np.isfinite(allv)]
    lo = min(np.percentile(allv, q), np.nanmin(core))
    hi = max(np.percentile(allv, 100 - q), np.nanmax(core))
    pad = 0.06 * (hi - lo)
    return lo - pad, hi + pad


@styled
def fig_compliance(session: SessionData) -> Figure:
    """Fig. 9: frequency-scaled complex compliance, raw per-bin vs log-binned H1, spikes marked.

    Raw points: Y/(C X) of every rfft bin of the band (Y = F[h^m], C and m the indenter's);
    binned: the H1 groups used by the fit with +-1 standard error bars; spikes: groups flagged
    by the robust trend test.
    """
    sp = session_analysis(session).spectrum
    s, p = inverse_prefix(sp.value)
    raw = compliance_parts(sp.bin_value)
    binned = compliance_parts(sp.value)
    se = sp.stderr
    fig = new_figure(8.0, 6.6)
    axes = fig.subplots(2, 1, sharex=True)
    for ax, r, b, label, letter in zip(axes, raw, binned, PART_LABEL, "ab", strict=True):
        lo, hi = _robust_limits([r * s], np.r_[(b - se) * s, (b + se) * s])
        n_out = int(np.count_nonzero((r * s < lo) | (r * s > hi)))
        ax.semilogx(
            sp.bin_freq_Hz,
            r * s,
            ls="none",
            marker=".",
            ms=1.2,
            color=C_RAW,
            alpha=0.5,
            rasterized=True,
            label=f"raw, every rfft bin ({r.size}; {n_out} outside the plot)",
        )
        ax.errorbar(
            sp.freq_Hz,
            b * s,
            yerr=se * s,
            ls="-",
            lw=0.8,
            marker="o",
            ms=3,
            color=C_BINNED,
            ecolor=C_BINNED,
            capsize=0,
            label=f"log-binned H1 ({len(sp)} groups, ±1 s.e.)",
        )
        if sp.n_spikes:
            ax.plot(
                sp.freq_Hz[sp.spike],
                b[sp.spike] * s,
                ls="none",
                marker="o",
                ms=9,
                mfc="none",
                mec=C_SPIKE,
                mew=1.4,
                label=f"flagged spikes ({sp.n_spikes}, down-weighted)",
            )
        ax.set_ylim(lo, hi)
        label_axes(ax, "", f"{label} ({p}Pa⁻¹)")
        ax.legend(loc="best")
        panel_letter(ax, letter)
    axes[0].set_title(
        f"Frequency-scaled complex compliance jωJ(jω) = F[h³ᐟ²]/(C₁ F[P]) "
        f"(Eq. 8 × jω), band {sp.band_Hz[0]:.3g}–{sp.band_Hz[1]:.4g} Hz",
        loc="left",
    )
    axes[1].set_xlabel("frequency f (Hz)")
    axes[1].set_xlim(sp.bin_freq_Hz[0] / 1.15, sp.bin_freq_Hz[-1] * 1.15)
    return fig


def model_grid(sp: Any, n: int = 400) -> NDArray[np.float64]:
    return np.geomspace(sp.band_Hz[0], sp.band_Hz[1], n)


@styled
def fig_prony_fit(session: SessionData) -> Figure:
    """Fig. 10: Prony fit over the binned data (storage and loss) and relative residuals.

    Solid: the joint fit; dashed: the paper method's average column (if computed).
    Residuals are (data - model) / |data| at the group centres, in percent.
    """
    a = session_analysis(session)
    sp = a.spectrum
    s, p = inverse_prefix(sp.value)
    fm = model_grid(sp)
    models: list[tuple[str, PronySeries, str, str]] = [
        (f"joint fit (n = {a.joint_fit.order})", a.joint_fit.series, C_JOINT, "-")
    ]
    if a.paper_fit is not None:
        models.append(
            ("paper method: average of Re and Im fits", a.paper_fit.series, C_PAPER, "--")
        )
    binned = compliance_parts(sp.value)
    se = sp.stderr
    fig = new_figure(9.0, 6.6)
    axes = fig.subplots(2, 2, sharex=True, height_ratios=(2.2, 1.0))
    for col, (b, label) in enumerate(zip(binned, PART_LABEL, strict=True)):
        ax, axr = axes[0, col], axes[1, col]
        ax.errorbar(
            sp.freq_Hz,
            b * s,
            yerr=se * s,
            ls="none",
            marker="o",
            ms=3.5,
            mfc="white",
            color=C_BINNED,
            label="data (log-binned H1, ±1 s.e.)",
        )
        if sp.n_spikes:
            ax.plot(
                sp.freq_Hz[sp.spike],
                b[sp.spike] * s,
                ls="none",
                marker="x",
                ms=7,
                color=C_SPIKE,
                label="flagged spikes",
            )
        for name, ser, color, ls in models:
            ax.semilogx(
                fm,
                compliance_parts(ser.scaled_complex(2 * np.pi * fm))[col] * s,
                color=color,
                ls=ls,
                lw=1.3,
                label=name,
            )
            at = compliance_parts(ser.scaled_complex(2 * np.pi * sp.freq_Hz))[col]
            axr.semilogx(
                sp.freq_Hz,
                (b - at) / np.abs(sp.value) * 100,
                color=color,
                ls=ls,
                marker=".",
                ms=3,
                lw=0.8,
            )
        axr.axhline(0, color="0.3", lw=0.6)
        ax.set_xscale("log")
        label_axes(
            ax, "", f"{label} ({p}Pa⁻¹)", ("(a) storage part" if col == 0 else "(b) loss part")
        )
        label_axes(axr, "frequency f (Hz)", "(data − model)/|data| (%)")
    axes[0, 0].legend(loc="best")
    axes[0, 1].set_xlim(sp.freq_Hz[0] / 1.3, sp.freq_Hz[-1] * 1.3)
    fig.suptitle(
        f"Prony-series fit of jωJ(jω) (Eq. 12 × jω): relative rms misfit "
        f"{a.joint_fit.relative_rms * 100:.2g} % (joint)",
        fontsize=9.5,
    )
    return fig


@styled
def fig_creep(session: SessionData) -> Figure:
    """Fig. 11: creep compliance J(t) (Eq. 10) on a log time axis with J(0) and J(inf).

    The shaded band is +-2 standard errors (delta method) of the joint fit; the hatched
    regions lie outside the measured band, t < 1/(2 pi f_max) or t > 1/(2 pi f_min).
    """
    a = session_analysis(session)
    ser = a.fit.series
    t = np.asarray(a.creep_time_s, dtype=float)
    J = np.asarray(a.creep_J_per_Pa, dtype=float)
    pos = t > 0
    t, J = t[pos], J[pos]
    j0, jinf = ser.J_instantaneous_per_Pa, ser.J_relaxed_per_Pa
    s, p = inverse_prefix(np.r_[J, j0, jinf])
    fig = new_figure(8.0, 5.0)
    ax = fig.subplots()
    sd = creep_band(ser, a.fit.covariance, t)
    if sd is not None:
        ax.fill_between(
            t,
            (J - 2 * sd) * s,
            (J + 2 * sd) * s,
            color=C_MEASURED,
            alpha=0.3,
            lw=0,
            label="±2 s.e. (delta method)",
        )
    ax.semilogx(
        t, J * s, color=C_MEASURED, lw=1.6, label=f"J(t), {a.fit.method} fit, n = {a.fit.order}"
    )
    if a.paper_fit is not None and a.fit.method != "paper":
        ax.semilogx(
            t,
            a.paper_fit.series.creep(t) * s,
            color=C_PAPER,
            ls="--",
            lw=1.1,
            label="paper method (average column)",
        )
    E0, Einf = a.instantaneous_modulus_Pa, a.relaxed_modulus_Pa
    e0s, e0p = si_prefix(E0)
    eis, eip = si_prefix(Einf)
    ax.axhline(j0 * s, color="tab:purple", ls=":", lw=1.0)
    ax.axhline(jinf * s, color="tab:brown", ls=":", lw=1.0)
    box = {"fc": "white", "ec": "none", "alpha": 0.8, "pad": 1.5}
    ax.text(
        t[-1],
        j0 * s,
        f"J(0) = {j0 * s:.4g} {p}Pa⁻¹ → instantaneous modulus 1/J(0) = {E0 * e0s:.4g} {e0p}Pa ",
        va="bottom",
        ha="right",
        color="tab:purple",
        bbox=box,
    )
    ax.text(
        t[0],
        jinf * s,
        f" J(∞) = J₀ = {jinf * s:.4g} {p}Pa⁻¹ → relaxed modulus 1/J(∞) = {Einf * eis:.4g} {eip}Pa",
        va="top",
        ha="left",
        color="tab:brown",
        bbox=box,
    )
    tau = np.asarray(ser.tau_s)
    ax.plot(
        tau,
        ser.creep(tau) * s,
        ls="none",
        marker="|",
        ms=12,
        mew=1.5,
        color="k",
        label="retardation times τᵢ",
    )
    f_lo, f_hi = a.spectrum.band_Hz
    t_lo, t_hi = 1 / (2 * np.pi * f_hi), 1 / (2 * np.pi * f_lo)
    if t[0] < t_lo:
        ax.axvspan(t[0], t_lo, color="0.85", lw=0, zorder=0, label="outside measured band")
    if t[-1] > t_hi:
        ax.axvspan(t_hi, t[-1], color="0.85", lw=0, zorder=0)
    pad = 0.08 * (jinf - j0) * s
    ax.set_ylim(j0 * s - pad, jinf * s + pad)
    ax.set_xlim(t[0], t[-1])
    label_axes(
        ax,
        "time t (s)",
        f"creep compliance J(t) ({p}Pa⁻¹)",
        "Creep compliance J(t) = J₀ + Σ Jᵢ exp(−t/τᵢ) (Eq. 10)",
    )
    ax.legend(loc="lower right", bbox_to_anchor=(1.0, 0.1))
    return fig


@styled
def fig_rheology(session: SessionData) -> Figure:
    """E'(f), E''(f) and tan(delta) on log axes, and E(t) beside J(t), of the fitted series.

    Everything comes from :mod:`nbvs_ros.core.model.rheology` through the analysis result
    (``dynamic_moduli``, ``relaxation``, ``creep_stderr_per_Pa``); bands are +-2 standard
    errors (first-order propagation of the fit covariance) where it is available.
    """
    a = session_analysis(session)
    dm = a.dynamic_moduli()
    f = dm.frequency_Hz
    fig = new_figure(9.0, 6.5)
    (axm, axj), (axt, axe) = fig.subplots(2, 2)
    sm, pm = si_prefix(np.r_[dm.storage_Pa, np.abs(dm.loss_Pa)])
    for y, se, color, lab in (
        (dm.storage_Pa, dm.storage_stderr_Pa, C_MEASURED, "storage E′ = Re E*"),
        (dm.loss_Pa, dm.loss_stderr_Pa, C_PAPER, "loss E″ = Im E*"),
    ):
        if se is not None:
            lo = np.clip(y - 2 * se, np.min(np.abs(y)) * 1e-3, None)
            axm.fill_between(f, lo * sm, (y + 2 * se) * sm, color=color, alpha=0.25, lw=0)
        axm.loglog(f, np.abs(y) * sm, color=color, lw=1.5, label=lab)
    axm.legend(loc="best")
    label_axes(axm, "frequency f (Hz)", f"modulus ({pm}Pa)", "E*(ω) = 1/J*(ω)")
    if dm.tan_delta_stderr is not None:
        axt.fill_between(
            f,
            dm.tan_delta - 2 * dm.tan_delta_stderr,
            dm.tan_delta + 2 * dm.tan_delta_stderr,
            color="tab:green",
            alpha=0.25,
            lw=0,
        )
    axt.semilogx(f, dm.tan_delta, color="tab:green", lw=1.5, label="tan δ")
    label_axes(axt, "frequency f (Hz)", "tan δ = E″/E′ (1)", "Loss tangent")
    t = np.asarray(a.creep_time_s, dtype=float)
    pos = t > 0
    J = np.asarray(a.creep_J_per_Pa, dtype=float)
    sj, pj = inverse_prefix(J[pos])
    sdj = a.creep_stderr_per_Pa()
    if sdj is not None:
        axj.fill_between(
            t[pos], (J - 2 * sdj)[pos] * sj, (J + 2 * sdj)[pos] * sj, color=C_MEASURED, alpha=0.25
        )
    axj.semilogx(t[pos], J[pos] * sj, color=C_MEASURED, lw=1.5, label="J(t)")
    label_axes(axj, "time t (s)", f"J(t) ({pj}Pa⁻¹)", "Creep compliance J(t)")
    rel = a.relaxation()
    if rel is not None:
        E = np.asarray(rel["modulus_Pa"], dtype=float)
        se_, pe = si_prefix(E[pos])
        if rel["modulus_stderr_Pa"] is not None:
            sdE = np.asarray(rel["modulus_stderr_Pa"], dtype=float)
            axe.fill_between(
                t[pos],
                (E - 2 * sdE)[pos] * se_,
                (E + 2 * sdE)[pos] * se_,
                color=C_PAPER,
                alpha=0.25,
            )
        axe.semilogx(t[pos], E[pos] * se_, color=C_PAPER, lw=1.5, label="E(t)")
        label_axes(axe, "time t (s)", f"E(t) ({pe}Pa)", "Relaxation modulus E(t) (interconverted)")
    else:
        axe.text(0.5, 0.5, "no decaying relaxation series", ha="center", transform=axe.transAxes)
        axe.set_axis_off()
    for ax, letter in zip((axm, axj, axt, axe), "abcd", strict=True):
        panel_letter(ax, letter)
    return fig


# --------------------------------------------------------------------------- comparisons
