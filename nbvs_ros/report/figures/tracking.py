"""Figures of the control side (paper Fig. 4-8): the z-axis frequency response, force
tracking, errors per iteration, deflections and the force/indentation spectra."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ...core.identification.spectra import (
    amplitude_spectrum,
    in_band_power_ratio,
    power_spectrum,
    welch_nperseg,
)
from ..data import (
    select_iteration,
    session_frequency_response,
)
from .style import (
    C_DESIRED,
    C_ERROR,
    C_HARD,
    C_INDENT,
    C_MEASURED,
    C_RAW,
    C_SOFT,
    envelope_indices,
    label_axes,
    mark_zoom,
    new_figure,
    panel_letter,
    plot_envelope,
    si_prefix,
    styled,
    zoom_slice,
)

if TYPE_CHECKING:  # pragma: no cover
    from ...session_data import RunData, SessionData


def _tracked_run(session: SessionData, iteration: int | None) -> tuple[RunData, str]:
    it = select_iteration(session, iteration)
    if it is None:
        return session.soft_run, "learned input on the soft sample"
    assert it.run is not None
    return it.run, (
        f"iteration {it.iteration}: E₂ = {it.e2_percent:.3g} %, E∞ = {it.einf_percent:.3g} %"
    )


# --------------------------------------------------------------------------- z response


@styled
def fig_frequency_response(session: SessionData, coherence_min: float = 0.9) -> Figure:
    """Fig. 5: z-axis frequency response identified from the hard-reference run itself.

    Magnitude in dB re 1 nm/V and unwrapped phase of the H1 estimate; points where the
    coherence is below ``coherence_min`` (outside the excitation band) are drawn in grey.
    """
    fr = session_frequency_response(session)
    fig = new_figure(8.0, 6.4)
    axm, axp, axc = fig.subplots(3, 1, sharex=True, height_ratios=(2.2, 1.4, 1.0))
    f_hi = min(session.sample_rate_Hz / 2, 2.0 * session.cutoff_Hz)
    sel = fr.freq_Hz <= f_hi
    f, H, coh = fr.freq_Hz[sel], fr.H[sel], fr.coherence[sel]
    good = coh >= coherence_min
    mag = 20 * np.log10(np.abs(H) / 1e-9)
    # unwrap over the identifiable points only (noise would make the unwrap drift)
    ph = np.full(f.size, np.nan)
    ph[good] = np.degrees(np.unwrap(np.angle(H[good])))
    axm.semilogx(
        f, mag, color=C_RAW, lw=0.7, label=f"coherence < {coherence_min:g} (not identifiable)"
    )
    axm.semilogx(
        f,
        np.where(good, mag, np.nan),
        color=C_MEASURED,
        lw=1.1,
        label=f"H1 estimate, coherence ≥ {coherence_min:g}",
    )
    axp.semilogx(f, ph, color=C_MEASURED, lw=1.1)
    dc_db = 20 * np.log10(fr.dc_gain / 1e-9)
    axm.axhline(
        dc_db - 3.0103,
        color="0.3",
        lw=0.7,
        ls="--",
        label=f"−3 dB re low-frequency gain {fr.dc_gain * 1e9:.3g} nm/V",
    )
    if fr.bandwidth_Hz is not None:
        for ax in (axm, axp, axc):
            ax.axvline(fr.bandwidth_Hz, color=C_ERROR, lw=0.9, ls="--")
        axm.annotate(
            f"first −3 dB crossing\n{fr.bandwidth_Hz:.0f} Hz",
            (fr.bandwidth_Hz, dc_db - 3.0103),
            xytext=(-10, -30),
            textcoords="offset points",
            ha="right",
            color=C_ERROR,
            arrowprops={"arrowstyle": "->", "color": C_ERROR, "lw": 0.8},
        )
    cut = session.cutoff_Hz
    for ax in (axm, axp, axc):
        ax.axvline(cut, color="0.4", lw=0.8, ls=":")
    axc.text(
        cut,
        0.5,
        f" trajectory\n cutoff\n {cut / 1e3:g} kHz",
        color="0.3",
        fontsize=7.5,
        va="center",
        ha="left",
    )
    if good.any():
        lo, hi = float(np.min(mag[good])), float(np.max(mag[good]))
        axm.set_ylim(min(lo, dc_db - 6) - 3, hi + 3)
    axc.semilogx(f, coh, color=C_MEASURED, lw=0.9)
    axc.set_ylim(0, 1.05)
    label_axes(
        axm,
        "",
        "|H| (dB re 1 nm/V)",
        "z-axis frequency response, drive voltage → deflection on the hard reference\n"
        f"(Welch H1 from the recorded run, {fr.nperseg}-sample Hann segments, "
        f"Δf = {session.sample_rate_Hz / fr.nperseg:.2g} Hz)",
    )
    label_axes(axp, "", "phase (°)")
    label_axes(axc, "frequency f (Hz)", "coherence γ² (0–1)")
    axm.legend(loc="lower left")
    axp.yaxis.set_major_locator(MaxNLocator(6, steps=[1, 2, 4.5, 9, 10]))
    axc.set_xlim(f[0], f[-1])
    for ax, letter in zip((axm, axp, axc), "abc", strict=True):
        panel_letter(ax, letter)
    return fig


# --------------------------------------------------------------------------- time domain


@styled
def fig_tracking(session: SessionData, iteration: int | None = None) -> Figure:
    """Fig. 4: desired vs measured force (whole record, zoom, tracking error in the zoom).

    ``iteration``: Table I number of the run to show; default the best-E2 iteration.
    """
    run, what = _tracked_run(session, iteration)
    fs = run.sample_rate_Hz
    zd = np.asarray(session.desired_force_N, dtype=float)
    z = np.asarray(run.force_N, dtype=float)
    n = min(zd.size, z.size)
    zd, z = zd[:n], z[:n]
    t = np.arange(n) / fs
    sl, t0, t1 = zoom_slice(n, fs)
    s, p = si_prefix(np.r_[zd, z])
    err = z - zd
    se, pe = si_prefix(err[sl])
    fig = new_figure(8.0, 7.0)
    ax1, ax2, ax3 = fig.subplots(3, 1, height_ratios=(1.2, 1.2, 0.9))
    plot_envelope(ax1, t, zd * s, color=C_RAW, lw=1.6, label="desired $z_d$")
    plot_envelope(ax1, t, z * s, color=C_MEASURED, lw=0.4, label="measured $F$")
    mark_zoom(ax1, t0, t1)
    ax1.set_xlim(0, t[-1])
    label_axes(
        ax1,
        "time t (s)",
        f"force ({p}N)",
        f"Force tracking, {what} (min/max envelope of {n} samples)",
    )
    ax1.legend(loc="upper right", ncols=3)
    tz = t[sl] * 1e3
    ax2.plot(tz, zd[sl] * s, color=C_DESIRED, lw=1.4, label="desired $z_d$")
    ax2.plot(
        tz, z[sl] * s, color=C_MEASURED, lw=0.9, ls="--", marker=".", ms=2.5, label="measured $F$"
    )
    ax2.set_xlim(t0 * 1e3, t1 * 1e3)
    label_axes(
        ax2,
        "time t (ms)",
        f"force ({p}N)",
        f"Zoom t ∈ [{t0:g}, {t1:g}] s (every sample, {fs / 1e3:g} kHz)",
    )
    ax2.legend(loc="upper right", ncols=2)
    ax3.plot(tz, err[sl] * se, color=C_ERROR, lw=0.9, marker=".", ms=2.5)
    ax3.axhline(0, color="0.3", lw=0.6)
    ax3.set_xlim(t0 * 1e3, t1 * 1e3)
    rms = float(np.sqrt(np.mean(err[sl] ** 2)))
    label_axes(
        ax3,
        "time t (ms)",
        f"$F - z_d$ ({pe}N)",
        f"Tracking error in the zoom window (rms {rms * se:.3g} {pe}N, "
        f"whole record rms {np.sqrt(np.mean(err**2)) * se:.3g} {pe}N)",
    )
    for ax, letter in zip((ax1, ax2, ax3), "abc", strict=True):
        panel_letter(ax, letter)
    return fig


@styled
def fig_iteration_errors(session: SessionData) -> Figure:
    """Table I as a plot: E2 and E∞ of the AC part (solid, the headline) and of the whole
    signal (dashed, diluted by the preload)."""
    its = session.iterations
    if not its:
        raise ValueError("session has no iterations")
    k = np.array([it.iteration for it in its])
    fig = new_figure(7.0, 4.0)
    ax = fig.subplots()
    series = (
        ("e2_ac_percent", "E₂ AC part (cf. paper Table I)", "tab:blue", "-", "o"),
        ("einf_ac_percent", "E∞ AC part (cf. paper Table I)", "tab:orange", "-", "s"),
        ("e2_percent", "E₂ whole signal (incl. preload)", "tab:blue", "--", "o"),
        ("einf_percent", "E∞ whole signal (incl. preload)", "tab:orange", "--", "s"),
    )
    allv = []
    for attr, label, color, ls, mk in series:
        v = np.array([getattr(it, attr) for it in its], dtype=float)
        allv.append(v)
        ax.plot(
            k,
            v,
            color=color,
            ls=ls,
            marker=mk,
            ms=5,
            mfc=color if ls == "-" else "white",
            label=label,
        )
    for it in its:
        ax.annotate(
            f"{it.e2_ac_percent:.3g}",
            (it.iteration, it.e2_ac_percent),
            xytext=(0, -11),
            textcoords="offset points",
            ha="center",
            fontsize=7,
            color="tab:blue",
        )
    best = select_iteration(session)
    if best is not None:
        ax.axvline(
            best.iteration,
            color="0.4",
            ls=":",
            lw=1.0,
            label=f"best E₂ (iteration {best.iteration}, shown in tracking figures)",
        )
    v = np.concatenate(allv)
    v = v[np.isfinite(v) & (v > 0)]
    if v.size and v.max() / v.min() > 20:
        ax.set_yscale("log")
        ax.set_ylim(v.min() / 2.5, v.max() * 2.0)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    label_axes(
        ax, "MIIC iteration (1 = run of u₀)", "relative error (%)", "Tracking error per iteration"
    )
    ax.legend(loc="upper right")
    return fig


@styled
def fig_deflections(session: SessionData) -> Figure:
    """Fig. 7: deflection on soft vs hard under the same input, zoom, indentation d_H - d_S."""
    ds, dh = session.soft_run.deflection_m, session.hard_run.deflection_m
    fs = session.soft_run.sample_rate_Hz
    n = min(ds.size, dh.size)
    ds, dh = ds[:n], dh[:n]
    h = dh - ds
    t = np.arange(n) / fs
    sl, t0, t1 = zoom_slice(n, fs)
    s, p = si_prefix(np.r_[ds, dh])
    sh, ph = si_prefix(h[sl])
    fig = new_figure(8.0, 7.0)
    ax1, ax2, ax3 = fig.subplots(3, 1, height_ratios=(1.2, 1.2, 0.9))
    plot_envelope(ax1, t, dh * s, color=C_HARD, lw=0.5, label="$d_H$ on hard reference")
    plot_envelope(ax1, t, ds * s, color=C_SOFT, lw=0.5, label="$d_S$ on soft sample")
    mark_zoom(ax1, t0, t1)
    ax1.set_xlim(0, t[-1])
    label_axes(
        ax1,
        "time t (s)",
        f"deflection ({p}m)",
        "Cantilever deflection under the same learned input (min/max envelope, "
        "normal load included)",
    )
    ax1.legend(loc="center right", ncols=3, fontsize=7.5)
    tz = t[sl] * 1e3
    ax2.plot(tz, dh[sl] * s, color=C_HARD, lw=1.0, label="$d_H$ hard")
    ax2.plot(tz, ds[sl] * s, color=C_SOFT, lw=1.0, label="$d_S$ soft")
    ax2.set_xlim(t0 * 1e3, t1 * 1e3)
    label_axes(
        ax2, "time t (ms)", f"deflection ({p}m)", f"Zoom t ∈ [{t0:g}, {t1:g}] s (every sample)"
    )
    ax2.legend(loc="center right", ncols=2)
    ax3.plot(tz, h[sl] * sh, color=C_INDENT, lw=1.0)
    ax3.set_xlim(t0 * 1e3, t1 * 1e3)
    label_axes(
        ax3,
        "time t (ms)",
        f"$Z_I = d_H - d_S$ ({ph}m)",
        f"Indentation in the zoom window (whole record: min {h.min() * sh:.4g} {ph}m, "
        f"mean {h.mean() * sh:.4g} {ph}m)",
    )
    for ax, letter in zip((ax1, ax2, ax3), "abc", strict=True):
        panel_letter(ax, letter)
    return fig


# --------------------------------------------------------------------------- spectra


@styled
def fig_force_spectra(session: SessionData, iteration: int | None = None) -> Figure:
    """Fig. 6: Welch PSD of the desired and the tracked force, and of the tracking error."""
    run, what = _tracked_run(session, iteration)
    fs = run.sample_rate_Hz
    zd = np.asarray(session.desired_force_N, dtype=float)
    z = np.asarray(run.force_N, dtype=float)
    n = min(zd.size, z.size)
    zd, z = zd[:n], z[:n]
    nps = welch_nperseg(n, fs)
    f, pd = power_spectrum(zd, fs, nps)
    _, pz = power_spectrum(z, fs, nps)
    _, pe = power_spectrum(z - zd, fs, nps)
    s, p = si_prefix(np.sqrt(np.r_[pd, pz]))
    s2 = s * s
    fig = new_figure(8.0, 6.0)
    ax1, ax2 = fig.subplots(2, 1, sharex=True, sharey=True)
    ax1.loglog(f, pz * s2, color=C_MEASURED, lw=1.0, label="tracked $F$")
    ax1.loglog(f, pd * s2, color=C_DESIRED, lw=0.8, ls="--", label="desired $z_d$")
    ax2.loglog(f, pe * s2, color=C_ERROR, lw=0.9, label="error $F - z_d$")
    ax2.loglog(
        f, pd * s2, color=C_DESIRED, lw=0.6, ls="--", alpha=0.5, label="desired $z_d$ (reference)"
    )
    for ax in (ax1, ax2):
        ax.axvline(session.cutoff_Hz, color="0.4", lw=0.8, ls=":")
        ax.legend(loc="center left")
    ratio = in_band_power_ratio(f, pe, pd, session.cutoff_Hz)
    unit = f"{p}N²/Hz"
    label_axes(
        ax1,
        "",
        f"PSD ({unit})",
        f"Power spectra of the desired and the tracked force\n({what}; Welch, "
        f"Hann, Δf = {fs / nps:.2g} Hz; dotted: cutoff {session.cutoff_Hz:g} Hz)",
    )
    label_axes(
        ax2,
        "frequency f (Hz)",
        f"PSD ({unit})",
        f"Power spectrum of the tracking error $F - z_d$ (in-band error/desired power "
        f"ratio {ratio:.2g})",
    )
    floor = np.nanmax(pd * s2) * 1e-12  # a zero-error record has no positive error power
    lo = max(np.nanmin(pe[pe > 0]) * s2 * 0.3, floor) if np.any(pe > 0) else floor
    ax1.set_ylim(lo, np.nanmax(np.r_[pd, pz]) * s2 * 5)
    ax2.set_xlim(f[0], f[-1])
    panel_letter(ax1, "a")
    panel_letter(ax2, "b")
    return fig


@styled
def fig_input_output_spectra(session: SessionData) -> Figure:
    """Fig. 8: magnitude spectra of the applied force P and the indentation h (record rfft)."""
    fs = session.soft_run.sample_rate_Hz
    f, A_p = amplitude_spectrum(session.soft_run.force_N, fs)
    _, A_h = amplitude_spectrum(session.indentation_m, fs)
    fig = new_figure(8.0, 6.0)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for ax, A, color, name, sym, unit in (
        (ax1, A_p, C_MEASURED, "force", "P", "N"),
        (ax2, A_h, C_INDENT, "indentation", "h", "m"),
    ):
        s, p = si_prefix(A)
        idx = envelope_indices(f, A, log=True)
        ax.loglog(f[idx], A[idx] * s, color=color, lw=0.7)
        ax.axvline(session.cutoff_Hz, color="0.4", lw=0.8, ls=":")
        inband = A[(f <= session.cutoff_Hz)]
        floor = (
            np.percentile(A[f > 1.2 * session.cutoff_Hz], 50)
            if np.any(f > 1.2 * session.cutoff_Hz)
            else inband.min()
        )
        ax.set_ylim(max(floor * s * 0.1, inband.max() * s * 1e-6), A.max() * s * 3)
        label_axes(
            ax,
            "",
            f"|{sym}(f)| amplitude ({p}{unit})",
            f"Spectrum of the {name} {sym}(t) (amplitude per rfft bin, Δf = "
            f"{fs / (2 * f.size):.2g} Hz, min/max envelope)",
        )
    ax2.set_xlabel("frequency f (Hz)")
    ax2.set_xlim(f[0], f[-1])
    panel_letter(ax1, "a")
    panel_letter(ax2, "b")
    return fig


# --------------------------------------------------------------------------- calibration
