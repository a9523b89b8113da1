"""Report figures (paper Fig. 4-11, Table I as a plot, multi-session comparisons).

Every function returns a :class:`matplotlib.figure.Figure` with an Agg canvas attached; no
pyplot, so no global figure state.  Inputs are :class:`~nbvs_ros.session_data.SessionData`
(SI arrays); axes are labelled in SI units with an engineering prefix chosen from the data.

Figures only draw: the numbers they show (Welch PSDs, the H1 frequency response and its -3 dB
crossing, amplitude spectra, the creep standard-error band) come from the ROS-free
:mod:`nbvs_ros.core.identification.spectra` and :mod:`nbvs_ros.core.model.prony`, session-level
selections from
:mod:`nbvs_ros.report.data` -- the same functions that fill ``results.json``.

Long time series are drawn with min/max decimation (:func:`envelope_indices`): every plotted
bin keeps its extreme samples, so the drawn envelope is exactly that of the data; zoom windows
are drawn at the full sample rate.  Nothing is smoothed.  Spectra use the compliance
convention of :mod:`nbvs_ros.core.identification.compliance` (numpy e^{-jwt}): storage compliance
J'(w) = Re[jw J(jw)], loss compliance J''(w) = -Im[jw J(jw)].
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import matplotlib as mpl
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator
from numpy.typing import ArrayLike, NDArray

from ..core.identification.spectra import (
    amplitude_spectrum,
    in_band_power_ratio,
    power_spectrum,
    welch_nperseg,
)
from ..core.model.prony import creep_band
from .data import (
    calibration_psd,
    force_curve_line,
    select_iteration,
    session_frequency_response,
)

if TYPE_CHECKING:  # pragma: no cover
    from ..core.identification.analysis import AnalysisResult
    from ..core.model.prony import PronySeries
    from ..session_data import CalibrationRecord, RunData, SessionData

#: Zoom window of Fig. 4 and 7 (s): t in [2, 2.01] s.
ZOOM_START_S = 2.0
ZOOM_WIDTH_S = 0.01
#: Points per trace after min/max decimation (about two per horizontal pixel).
ENVELOPE_POINTS = 4000

C_DESIRED = "black"
C_MEASURED = "tab:blue"
C_ERROR = "tab:red"
C_SOFT = "tab:orange"
C_HARD = "tab:blue"
C_INDENT = "tab:green"
C_RAW = "0.65"
C_BINNED = "tab:blue"
C_SPIKE = "tab:red"
C_JOINT = "tab:red"
C_PAPER = "tab:green"

_STYLE = {
    "font.size": 9.0,
    "axes.titlesize": 9.5,
    "axes.labelsize": 9.0,
    "legend.fontsize": 8.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "axes.grid": True,
    "grid.alpha": 0.35,
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.0,
    "axes.formatter.useoffset": False,
    "axes.formatter.limits": (-4, 5),
    "legend.framealpha": 0.85,
}

_PREFIXES = (
    (1e-15, "f"),
    (1e-12, "p"),
    (1e-9, "n"),
    (1e-6, "µ"),
    (1e-3, "m"),
    (1.0, ""),
    (1e3, "k"),
    (1e6, "M"),
    (1e9, "G"),
)


def _styled(func: Callable[..., Figure]) -> Callable[..., Figure]:
    """Create the figure under the report style (rc restored afterwards)."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Figure:
        with mpl.rc_context(_STYLE):
            return func(*args, **kwargs)

    return wrapper


def new_figure(width_in: float, height_in: float) -> Figure:
    """A constrained-layout Figure with its own Agg canvas (no pyplot)."""
    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


# --------------------------------------------------------------------------- helpers


def si_prefix(values: ArrayLike) -> tuple[float, str]:
    """(scale, prefix) such that ``values * scale`` has its largest magnitude in [1, 1000)."""
    a = np.abs(np.asarray(values)).astype(float)
    a = a[np.isfinite(a) & (a > 0)]
    if a.size == 0:
        return 1.0, ""
    m = float(np.max(a))
    for factor, name in reversed(_PREFIXES):
        if m >= factor * (1 - 1e-9):
            return 1.0 / factor, name
    return 1.0 / _PREFIXES[0][0], _PREFIXES[0][1]


def inverse_prefix(values: ArrayLike) -> tuple[float, str]:
    """(scale, prefix) for a reciprocal unit (1/Pa -> 1/kPa, 1/MPa, ...), magnitude >= 1."""
    a = np.abs(np.asarray(values)).astype(float)
    a = a[np.isfinite(a) & (a > 0)]
    if a.size == 0:
        return 1.0, ""
    m = float(np.max(a))
    for factor, name in _PREFIXES[5:]:
        if m * factor >= 1.0 - 1e-9:
            return factor, name
    return _PREFIXES[-1][0], _PREFIXES[-1][1]


def envelope_indices(
    x: ArrayLike, y: ArrayLike, n_points: int = ENVELOPE_POINTS, log: bool = False
) -> NDArray[np.int64]:
    """Indices of a min/max decimation of y(x) (x ascending) to about ``n_points`` points.

    x is cut into ``n_points // 2`` equal bins (in log10 x when ``log``); each bin keeps the
    samples of its minimum and maximum y (all of its samples if it has at most two), in x order.
    A line through the kept samples has the same envelope as the full data at that resolution.
    """
    xa = np.asarray(x, dtype=float)
    ya = np.asarray(y, dtype=float)
    n = xa.size
    n_bins = max(1, n_points // 2)
    if n <= n_points:
        return np.arange(n)
    u = np.log10(xa) if log else xa
    lo, hi = float(u[0]), float(u[-1])
    span = hi - lo if hi > lo else 1.0
    gid = np.minimum(((u - lo) / span * n_bins).astype(np.int64), n_bins - 1)
    order = np.lexsort((ya, gid))  # by bin, then by y
    g_sorted = gid[order]
    first = np.flatnonzero(np.r_[True, g_sorted[1:] != g_sorted[:-1]])
    last = np.r_[first[1:] - 1, n - 1]
    keep = np.unique(np.r_[order[first], order[last]])
    return keep


def zoom_window(
    duration_s: float, start_s: float = ZOOM_START_S, width_s: float = ZOOM_WIDTH_S
) -> tuple[float, float]:
    """The paper's zoom window [2, 2.01] s, or a window of the same width centred in a
    record too short for it."""
    if start_s + width_s <= duration_s:
        return start_s, start_s + width_s
    width = min(width_s, duration_s)
    mid = 0.5 * duration_s
    return mid - 0.5 * width, mid + 0.5 * width


def _zoom_slice(n: int, fs: float) -> tuple[slice, float, float]:
    t0, t1 = zoom_window(n / fs)
    i0, i1 = int(np.floor(t0 * fs)), min(n, int(np.ceil(t1 * fs)) + 1)
    return slice(i0, i1), t0, t1


def _plot_envelope(ax: Axes, t: NDArray, y: NDArray, **kw: Any) -> None:
    idx = envelope_indices(t, y)
    ax.plot(t[idx], y[idx], **kw)


def _mark_zoom(ax: Axes, t0: float, t1: float) -> None:
    """Mark the zoom window (a few pixels wide at most) with an edged span and a legend entry."""
    ax.axvspan(
        t0, t1, fc=C_ERROR, ec=C_ERROR, lw=1.5, alpha=0.6, label=f"zoom window (b), {t0:g}–{t1:g} s"
    )


def _label(ax: Axes, x: str, y: str, title: str | None = None) -> None:
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    if title:
        ax.set_title(title, loc="left")


def _panel(ax: Axes, letter: str) -> None:
    ax.text(
        -0.01,
        1.02,
        f"({letter})",
        transform=ax.transAxes,
        ha="right",
        va="bottom",
        fontweight="bold",
    )


def _tracked_run(session: SessionData, iteration: int | None) -> tuple[RunData, str]:
    it = select_iteration(session, iteration)
    if it is None:
        return session.soft_run, "learned input on the soft sample"
    assert it.run is not None
    return it.run, (
        f"iteration {it.iteration}: E₂ = {it.e2_percent:.3g} %, E∞ = {it.einf_percent:.3g} %"
    )


# --------------------------------------------------------------------------- z response


@_styled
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
    _label(
        axm,
        "",
        "|H| (dB re 1 nm/V)",
        "z-axis frequency response, drive voltage → deflection on the hard reference\n"
        f"(Welch H1 from the recorded run, {fr.nperseg}-sample Hann segments, "
        f"Δf = {session.sample_rate_Hz / fr.nperseg:.2g} Hz)",
    )
    _label(axp, "", "phase (°)")
    _label(axc, "frequency f (Hz)", "coherence γ² (0–1)")
    axm.legend(loc="lower left")
    axp.yaxis.set_major_locator(MaxNLocator(6, steps=[1, 2, 4.5, 9, 10]))
    axc.set_xlim(f[0], f[-1])
    for ax, letter in zip((axm, axp, axc), "abc", strict=True):
        _panel(ax, letter)
    return fig


# --------------------------------------------------------------------------- time domain


@_styled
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
    sl, t0, t1 = _zoom_slice(n, fs)
    s, p = si_prefix(np.r_[zd, z])
    err = z - zd
    se, pe = si_prefix(err[sl])
    fig = new_figure(8.0, 7.0)
    ax1, ax2, ax3 = fig.subplots(3, 1, height_ratios=(1.2, 1.2, 0.9))
    _plot_envelope(ax1, t, zd * s, color=C_RAW, lw=1.6, label="desired $z_d$")
    _plot_envelope(ax1, t, z * s, color=C_MEASURED, lw=0.4, label="measured $F$")
    _mark_zoom(ax1, t0, t1)
    ax1.set_xlim(0, t[-1])
    _label(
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
    _label(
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
    _label(
        ax3,
        "time t (ms)",
        f"$F - z_d$ ({pe}N)",
        f"Tracking error in the zoom window (rms {rms * se:.3g} {pe}N, "
        f"whole record rms {np.sqrt(np.mean(err**2)) * se:.3g} {pe}N)",
    )
    for ax, letter in zip((ax1, ax2, ax3), "abc", strict=True):
        _panel(ax, letter)
    return fig


@_styled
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
    _label(
        ax, "MIIC iteration (1 = run of u₀)", "relative error (%)", "Tracking error per iteration"
    )
    ax.legend(loc="upper right")
    return fig


@_styled
def fig_deflections(session: SessionData) -> Figure:
    """Fig. 7: deflection on soft vs hard under the same input, zoom, indentation d_H - d_S."""
    ds, dh = session.soft_run.deflection_m, session.hard_run.deflection_m
    fs = session.soft_run.sample_rate_Hz
    n = min(ds.size, dh.size)
    ds, dh = ds[:n], dh[:n]
    h = dh - ds
    t = np.arange(n) / fs
    sl, t0, t1 = _zoom_slice(n, fs)
    s, p = si_prefix(np.r_[ds, dh])
    sh, ph = si_prefix(h[sl])
    fig = new_figure(8.0, 7.0)
    ax1, ax2, ax3 = fig.subplots(3, 1, height_ratios=(1.2, 1.2, 0.9))
    _plot_envelope(ax1, t, dh * s, color=C_HARD, lw=0.5, label="$d_H$ on hard reference")
    _plot_envelope(ax1, t, ds * s, color=C_SOFT, lw=0.5, label="$d_S$ on soft sample")
    _mark_zoom(ax1, t0, t1)
    ax1.set_xlim(0, t[-1])
    _label(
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
    _label(ax2, "time t (ms)", f"deflection ({p}m)", f"Zoom t ∈ [{t0:g}, {t1:g}] s (every sample)")
    ax2.legend(loc="center right", ncols=2)
    ax3.plot(tz, h[sl] * sh, color=C_INDENT, lw=1.0)
    ax3.set_xlim(t0 * 1e3, t1 * 1e3)
    _label(
        ax3,
        "time t (ms)",
        f"$Z_I = d_H - d_S$ ({ph}m)",
        f"Indentation in the zoom window (whole record: min {h.min() * sh:.4g} {ph}m, "
        f"mean {h.mean() * sh:.4g} {ph}m)",
    )
    for ax, letter in zip((ax1, ax2, ax3), "abc", strict=True):
        _panel(ax, letter)
    return fig


# --------------------------------------------------------------------------- spectra


@_styled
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
    _label(
        ax1,
        "",
        f"PSD ({unit})",
        f"Power spectra of the desired and the tracked force\n({what}; Welch, "
        f"Hann, Δf = {fs / nps:.2g} Hz; dotted: cutoff {session.cutoff_Hz:g} Hz)",
    )
    _label(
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
    _panel(ax1, "a")
    _panel(ax2, "b")
    return fig


@_styled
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
        _label(
            ax,
            "",
            f"|{sym}(f)| amplitude ({p}{unit})",
            f"Spectrum of the {name} {sym}(t) (amplitude per rfft bin, Δf = "
            f"{fs / (2 * f.size):.2g} Hz, min/max envelope)",
        )
    ax2.set_xlabel("frequency f (Hz)")
    ax2.set_xlim(f[0], f[-1])
    _panel(ax1, "a")
    _panel(ax2, "b")
    return fig


# --------------------------------------------------------------------------- calibration


@_styled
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
    _label(
        ax,
        "",
        "photodiode V (V)",
        f"Force curve {c.curve_id} on the {c.surface or '?'} surface (z: toward the tip)",
    )
    axr.set_xlabel(f"stage z ({pz}m)")
    ax.legend(loc="upper left")
    _panel(ax, "a")
    return fig


@_styled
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
    _label(ax, "frequency f (Hz)", "PSD (V²/Hz)", f"Thermal noise of the free lever ({th.run_id})")
    ax.legend(loc="lower left")
    _panel(ax, "b")
    return fig


# --------------------------------------------------------------------------- compliance


def _parts(v: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(storage J' = Re, loss J'' = -Im) of jw J(jw)."""
    c = np.asarray(v, dtype=complex)
    return c.real, -c.imag


_PART_LABEL = ("storage J′(ω) = Re[jωJ(jω)]", "loss J″(ω) = −Im[jωJ(jω)]")


def _analysis(session: SessionData) -> AnalysisResult:
    if session.analysis is None:
        raise ValueError(f"session {session.session_id!r} has no analysis result")
    return session.analysis  # type: ignore[return-value]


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


@_styled
def fig_compliance(session: SessionData) -> Figure:
    """Fig. 9: frequency-scaled complex compliance, raw per-bin vs log-binned H1, spikes marked.

    Raw points: Y/(C X) of every rfft bin of the band (Y = F[h^m], C and m the indenter's);
    binned: the H1 groups used by the fit with +-1 standard error bars; spikes: groups flagged
    by the robust trend test.
    """
    sp = _analysis(session).spectrum
    s, p = inverse_prefix(sp.value)
    raw = _parts(sp.bin_value)
    binned = _parts(sp.value)
    se = sp.stderr
    fig = new_figure(8.0, 6.6)
    axes = fig.subplots(2, 1, sharex=True)
    for ax, r, b, label, letter in zip(axes, raw, binned, _PART_LABEL, "ab", strict=True):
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
        _label(ax, "", f"{label} ({p}Pa⁻¹)")
        ax.legend(loc="best")
        _panel(ax, letter)
    axes[0].set_title(
        f"Frequency-scaled complex compliance jωJ(jω) = F[h³ᐟ²]/(C₁ F[P]) "
        f"(Eq. 8 × jω), band {sp.band_Hz[0]:.3g}–{sp.band_Hz[1]:.4g} Hz",
        loc="left",
    )
    axes[1].set_xlabel("frequency f (Hz)")
    axes[1].set_xlim(sp.bin_freq_Hz[0] / 1.15, sp.bin_freq_Hz[-1] * 1.15)
    return fig


def _model_grid(sp: Any, n: int = 400) -> NDArray[np.float64]:
    return np.geomspace(sp.band_Hz[0], sp.band_Hz[1], n)


@_styled
def fig_prony_fit(session: SessionData) -> Figure:
    """Fig. 10: Prony fit over the binned data (storage and loss) and relative residuals.

    Solid: the joint fit; dashed: the paper method's average column (if computed).
    Residuals are (data - model) / |data| at the group centres, in percent.
    """
    a = _analysis(session)
    sp = a.spectrum
    s, p = inverse_prefix(sp.value)
    fm = _model_grid(sp)
    models: list[tuple[str, PronySeries, str, str]] = [
        (f"joint fit (n = {a.joint_fit.order})", a.joint_fit.series, C_JOINT, "-")
    ]
    if a.paper_fit is not None:
        models.append(
            ("paper method: average of Re and Im fits", a.paper_fit.series, C_PAPER, "--")
        )
    binned = _parts(sp.value)
    se = sp.stderr
    fig = new_figure(9.0, 6.6)
    axes = fig.subplots(2, 2, sharex=True, height_ratios=(2.2, 1.0))
    for col, (b, label) in enumerate(zip(binned, _PART_LABEL, strict=True)):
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
                _parts(ser.scaled_complex(2 * np.pi * fm))[col] * s,
                color=color,
                ls=ls,
                lw=1.3,
                label=name,
            )
            at = _parts(ser.scaled_complex(2 * np.pi * sp.freq_Hz))[col]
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
        _label(ax, "", f"{label} ({p}Pa⁻¹)", ("(a) storage part" if col == 0 else "(b) loss part"))
        _label(axr, "frequency f (Hz)", "(data − model)/|data| (%)")
    axes[0, 0].legend(loc="best")
    axes[0, 1].set_xlim(sp.freq_Hz[0] / 1.3, sp.freq_Hz[-1] * 1.3)
    fig.suptitle(
        f"Prony-series fit of jωJ(jω) (Eq. 12 × jω): relative rms misfit "
        f"{a.joint_fit.relative_rms * 100:.2g} % (joint)",
        fontsize=9.5,
    )
    return fig


@_styled
def fig_creep(session: SessionData) -> Figure:
    """Fig. 11: creep compliance J(t) (Eq. 10) on a log time axis with J(0) and J(inf).

    The shaded band is +-2 standard errors (delta method) of the joint fit; the hatched
    regions lie outside the measured band, t < 1/(2 pi f_max) or t > 1/(2 pi f_min).
    """
    a = _analysis(session)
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
    _label(
        ax,
        "time t (s)",
        f"creep compliance J(t) ({p}Pa⁻¹)",
        "Creep compliance J(t) = J₀ + Σ Jᵢ exp(−t/τᵢ) (Eq. 10)",
    )
    ax.legend(loc="lower right", bbox_to_anchor=(1.0, 0.1))
    return fig


@_styled
def fig_rheology(session: SessionData) -> Figure:
    """E'(f), E''(f) and tan(delta) on log axes, and E(t) beside J(t), of the fitted series.

    Everything comes from :mod:`nbvs_ros.core.model.rheology` through the analysis result
    (``dynamic_moduli``, ``relaxation``, ``creep_stderr_per_Pa``); bands are +-2 standard
    errors (first-order propagation of the fit covariance) where it is available.
    """
    a = _analysis(session)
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
    _label(axm, "frequency f (Hz)", f"modulus ({pm}Pa)", "E*(ω) = 1/J*(ω)")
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
    _label(axt, "frequency f (Hz)", "tan δ = E″/E′ (1)", "Loss tangent")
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
    _label(axj, "time t (s)", f"J(t) ({pj}Pa⁻¹)", "Creep compliance J(t)")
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
        _label(axe, "time t (s)", f"E(t) ({pe}Pa)", "Relaxation modulus E(t) (interconverted)")
    else:
        axe.text(0.5, 0.5, "no decaying relaxation series", ha="center", transform=axe.transAxes)
        axe.set_axis_off()
    for ax, letter in zip((axm, axj, axt, axe), "abcd", strict=True):
        _panel(ax, letter)
    return fig


# --------------------------------------------------------------------------- comparisons


def _session_colors(n: int) -> list[Any]:
    cmap = mpl.colormaps["tab10"]
    return [cmap(i % 10) for i in range(n)]


_LINESTYLES = ("-", "--", "-.", ":")


@_styled
def fig_compare_compliance(sessions: Sequence[SessionData]) -> Figure:
    """Binned storage and loss compliance of several sessions with their fits (lines)."""
    if not sessions:
        raise ValueError("no sessions to compare")
    ans = [_analysis(x) for x in sessions]
    s, p = inverse_prefix(np.concatenate([a.spectrum.value for a in ans]))
    fig = new_figure(8.0, 6.4)
    axes = fig.subplots(2, 1, sharex=True)
    for k, (sess, a, color) in enumerate(
        zip(sessions, ans, _session_colors(len(sessions)), strict=True)
    ):
        sp = a.spectrum
        fm = _model_grid(sp)
        model = _parts(a.fit.series.scaled_complex(2 * np.pi * fm))
        for col, ax in enumerate(axes):
            b = _parts(sp.value)[col]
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
    for ax, label, letter in zip(axes, _PART_LABEL, "ab", strict=True):
        ax.set_xscale("log")
        _label(ax, "", f"{label} ({p}Pa⁻¹)")
        _panel(ax, letter)
    axes[0].set_title("Frequency-scaled complex compliance, session comparison", loc="left")
    axes[0].legend(loc="best")
    axes[1].set_xlabel("frequency f (Hz)")
    return fig


@_styled
def fig_compare_creep(sessions: Sequence[SessionData]) -> Figure:
    """Creep compliance J(t) of several sessions on one log time axis."""
    if not sessions:
        raise ValueError("no sessions to compare")
    ans = [_analysis(x) for x in sessions]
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
    _label(
        ax,
        "time t (s)",
        f"creep compliance J(t) ({p}Pa⁻¹)",
        "Creep compliance J(t) (Eq. 10), session comparison",
    )
    ax.legend(loc="lower right")
    return fig
