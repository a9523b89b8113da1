"""Comparison figures of several sessions: compliance and creep overlays."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import matplotlib as mpl
import numpy as np
from matplotlib.figure import Figure

from .material import PART_LABEL, compliance_parts, model_grid, session_analysis
from .style import inverse_prefix, label_axes, new_figure, panel_letter, styled

if TYPE_CHECKING:  # pragma: no cover
    from ...session_data import SessionData


def _session_colors(n: int) -> list[Any]:
    cmap = mpl.colormaps["tab10"]
    return [cmap(i % 10) for i in range(n)]


_LINESTYLES = ("-", "--", "-.", ":")


@styled
def fig_compare_compliance(sessions: Sequence[SessionData]) -> Figure:
    """Binned storage and loss compliance of several sessions with their fits (lines)."""
    if not sessions:
        raise ValueError("no sessions to compare")
    ans = [session_analysis(x) for x in sessions]
    s, p = inverse_prefix(np.concatenate([a.spectrum.value for a in ans]))
    fig = new_figure(8.0, 6.4)
    axes = fig.subplots(2, 1, sharex=True)
    for k, (sess, a, color) in enumerate(
        zip(sessions, ans, _session_colors(len(sessions)), strict=True)
    ):
        sp = a.spectrum
        fm = model_grid(sp)
        model = compliance_parts(a.fit.series.scaled_complex(2 * np.pi * fm))
        for col, ax in enumerate(axes):
            b = compliance_parts(sp.value)[col]
            ax.errorbar(
                sp.freq_Hz,
                b * s,
                yerr=sp.stderr * s,
                ls="none",
                marker="o",
                ms=3,
                mfc="white",
                color=color,
            )
            ax.semilogx(
                fm,
                model[col] * s,
                color=color,
                lw=1.1,
                ls=_LINESTYLES[k % 4],
                label=f"{sess.session_id}: data ±1 s.e. (o), {a.fit.method} fit "
                f"n = {a.fit.order} (line)",
            )
    for ax, label, letter in zip(axes, PART_LABEL, "ab", strict=True):
        ax.set_xscale("log")
        label_axes(ax, "", f"{label} ({p}Pa⁻¹)")
        panel_letter(ax, letter)
    axes[0].set_title("Frequency-scaled complex compliance, session comparison", loc="left")
    axes[0].legend(loc="best")
    axes[1].set_xlabel("frequency f (Hz)")
    return fig


@styled
def fig_compare_creep(sessions: Sequence[SessionData]) -> Figure:
    """Creep compliance J(t) of several sessions on one log time axis."""
    if not sessions:
        raise ValueError("no sessions to compare")
    ans = [session_analysis(x) for x in sessions]
    s, p = inverse_prefix(np.concatenate([a.creep_J_per_Pa for a in ans]))
    fig = new_figure(8.0, 4.8)
    ax = fig.subplots()
    for k, (sess, a, color) in enumerate(
        zip(sessions, ans, _session_colors(len(sessions)), strict=True)
    ):
        t = np.asarray(a.creep_time_s)
        pos = t > 0
        ax.semilogx(
            t[pos],
            np.asarray(a.creep_J_per_Pa)[pos] * s,
            color=color,
            lw=1.4,
            ls=_LINESTYLES[k % 4],
            label=(
                f"{sess.session_id}: 1/J(0) = {a.instantaneous_modulus_Pa / 1e3:.4g}"
                f" kPa, 1/J(∞) = {a.relaxed_modulus_Pa / 1e3:.4g} kPa"
            ),
        )
    label_axes(
        ax,
        "time t (s)",
        f"creep compliance J(t) ({p}Pa⁻¹)",
        "Creep compliance J(t) (Eq. 10), session comparison",
    )
    ax.legend(loc="lower right")
    return fig
