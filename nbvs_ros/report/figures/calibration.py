"""Figures of a calibration: the force curve with its fitted contact line (InvOLS) and the
thermal PSD with its SHO fit."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from ..data import (
    calibration_psd,
    force_curve_line,
)
from .style import (
    C_BINNED,
    C_JOINT,
    C_MEASURED,
    C_RAW,
    envelope_indices,
    label_axes,
    new_figure,
    panel_letter,
    si_prefix,
    styled,
)

if TYPE_CHECKING:  # pragma: no cover
    from ...session_data import CalibrationRecord


@styled
def fig_calibration_force_curve(record: CalibrationRecord) -> Figure:
    """Cantilever calibration (a): the sensitivity force curve on the hard reference.

    Photodiode V (mean of each ramp point, ±1 standard error) vs stage z; the points of the
    line fit filled; the fitted contact line V = V_free + slope (z - z_c) (its intercept
    from :func:`~nbvs_ros.report.data.force_curve_line`) with the free level before z_c;
    lower panel: residuals of the fitted points.
    """
    c = record.force_curve
    assert c is not None
    fig = new_figure(8.0, 5.6)
    ax, axr = fig.subplots(2, 1, sharex=True, height_ratios=(3, 1))
    sz, pz = si_prefix(c.z_m)
    z = c.z_m * sz
    sem = c.photodiode_sem_V if c.photodiode_sem_V is not None else None
    ax.errorbar(
        z,
        c.photodiode_V,
        yerr=sem,
        fmt="o",
        ms=3.5,
        mfc="white",
        color=C_RAW,
        mec="0.45",
        lw=0.8,
        label=f"ramp points ({c.z_m.size}, mean of {c.samples_per_point} samples)",
    )
    line = force_curve_line(c)
    if c.fitted.any():
        ax.plot(
            z[c.fitted],
            c.photodiode_V[c.fitted],
            "o",
            ms=4.0,
            color=C_MEASURED,
            label=f"fitted points ({int(c.fitted.sum())})",
        )
    if line is not None:
        a, v_free = line
        zl = np.linspace(c.contact_z_m, float(c.z_m.max()), 50)
        cal = record.result or {}
        inv = 1.0 / c.slope_V_per_m
        # the result's stderr is this curve's when its C_t came from it
        se = cal.get("sensitivity_m_per_V_stderr") if cal.get("force_curve_id") else None
        inv_txt = f"{inv * 1e9:.5g}" + (f" ± {se * 1e9:.2g}" if isinstance(se, float) else "")
        ax.plot(
            zl * sz,
            v_free + c.slope_V_per_m * (zl - c.contact_z_m),
            color=C_JOINT,
            lw=1.4,
            label=f"contact line: slope {c.slope_V_per_m:.5g} V/m, InvOLS C_t = 1/slope = "
            f"{inv_txt} nm/V",
        )
        zf = c.z_m[c.z_m <= c.contact_z_m]
        if zf.size:
            ax.plot(
                [float(zf.min()) * sz, c.contact_z_m * sz],
                [v_free, v_free],
                color=C_JOINT,
                lw=1.0,
                ls="--",
                label=f"free level {v_free:.4g} V",
            )
        ax.axvline(
            c.contact_z_m * sz,
            color="0.4",
            lw=0.8,
            ls=":",
            label=f"contact z_c = {c.contact_z_m * sz:.5g} {pz}m",
        )
        res = c.photodiode_V[c.fitted] - (a + c.slope_V_per_m * c.z_m[c.fitted])
        sr, pr = si_prefix(res)
        axr.plot(z[c.fitted], res * sr, "o", ms=3.5, color=C_MEASURED)
        axr.axhline(0.0, color="0.3", lw=0.8)
        axr.set_ylabel(f"residual ({pr}V)")
    else:
        axr.text(0.5, 0.5, "no fit recorded", transform=axr.transAxes, ha="center", va="center")
    label_axes(
        ax,
        "",
        "photodiode V (V)",
        f"Force curve {c.curve_id} on the {c.surface or '?'} surface (z: toward the tip)",
    )
    axr.set_xlabel(f"stage z ({pz}m)")
    ax.legend(loc="upper left")
    panel_letter(ax, "a")
    return fig


@styled
def fig_calibration_thermal(record: CalibrationRecord) -> Figure:
    """Cantilever calibration (b): Welch PSD of the thermal record with the SHO + floor model.

    PSD and model from :func:`~nbvs_ros.report.data.calibration_psd` (the recorded fit's
    parameters, or a refit when the result lacks them: the legend says which); the fitted
    band shaded, f0 dotted.  Log-log, min/max decimated on the log frequency axis.
    """
    th = record.thermal
    assert th is not None
    cp = calibration_psd(record)
    fig = new_figure(8.0, 4.6)
    ax = fig.subplots()
    if cp is None:
        ax.text(
            0.5,
            0.5,
            "thermal record too short for a PSD",
            transform=ax.transAxes,
            ha="center",
            va="center",
        )
        return fig
    f, p = cp.f_Hz, cp.psd_V2_per_Hz
    pos = p > 0
    idx = envelope_indices(f[pos], p[pos], log=True)
    ax.loglog(
        f[pos][idx],
        p[pos][idx],
        color=C_RAW,
        lw=0.6,
        label=f"Welch PSD ({th.photodiode_V.size} samples at {th.sample_rate_Hz / 1e3:g} "
        f"kHz, n_eff = {cp.n_averages:.0f})",
    )
    if cp.band_Hz is not None:
        ax.axvspan(
            *cp.band_Hz,
            color=C_BINNED,
            alpha=0.08,
            label=f"fit band {cp.band_Hz[0] / 1e3:.4g}–{cp.band_Hz[1] / 1e3:.4g} kHz",
        )
    if cp.model_V2_per_Hz is not None and cp.params is not None:
        a, f0, q, b = cp.params
        what = "recorded fit" if cp.source == "recorded" else "refit (fit_sho)"
        ax.loglog(
            f,
            cp.model_V2_per_Hz,
            color=C_JOINT,
            lw=1.3,
            label=f"SHO + floor, {what}: f0 = {f0 / 1e3:.5g} kHz, Q = {q:.4g}",
        )
        if b > 0:
            ax.axhline(b, color=C_JOINT, lw=0.8, ls="--", label=f"white floor B = {b:.3g} V²/Hz")
        ax.axvline(f0, color="0.4", lw=0.8, ls=":")
    elif cp.note:
        ax.text(0.02, 0.04, cp.note, transform=ax.transAxes, fontsize=7.5)
    fin = p[pos]
    ax.set_ylim(float(np.min(fin)) * 0.3, float(np.max(fin)) * 5)
    ax.set_xlim(float(f[0]), float(f[-1]))
    label_axes(
        ax, "frequency f (Hz)", "PSD (V²/Hz)", f"Thermal noise of the free lever ({th.run_id})"
    )
    ax.legend(loc="lower left")
    panel_letter(ax, "b")
    return fig


# --------------------------------------------------------------------------- compliance
