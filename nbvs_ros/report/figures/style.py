"""Figure style and drawing helpers shared by every report figure: colours, the Agg figure
factory, engineering prefixes, min/max envelopes and zoom windows, panel labels."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import matplotlib as mpl
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:  # pragma: no cover
    pass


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

_STYLE: Any = {  # matplotlib types rc keys as Literals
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


def styled(func: Callable[..., Figure]) -> Callable[..., Figure]:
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


def zoom_slice(n: int, fs: float) -> tuple[slice, float, float]:
    t0, t1 = zoom_window(n / fs)
    i0, i1 = int(np.floor(t0 * fs)), min(n, int(np.ceil(t1 * fs)) + 1)
    return slice(i0, i1), t0, t1


def plot_envelope(ax: Axes, t: NDArray, y: NDArray, **kw: Any) -> None:
    idx = envelope_indices(t, y)
    ax.plot(t[idx], y[idx], **kw)


def mark_zoom(ax: Axes, t0: float, t1: float) -> None:
    """Mark the zoom window (a few pixels wide at most) with an edged span and a legend entry."""
    ax.axvspan(
        t0, t1, fc=C_ERROR, ec=C_ERROR, lw=1.5, alpha=0.6, label=f"zoom window (b), {t0:g}–{t1:g} s"
    )


def label_axes(ax: Axes, x: str, y: str, title: str | None = None) -> None:
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    if title:
        ax.set_title(title, loc="left")


def panel_letter(ax: Axes, letter: str) -> None:
    ax.text(
        -0.01,
        1.02,
        f"({letter})",
        transform=ax.transAxes,
        ha="right",
        va="bottom",
        fontweight="bold",
    )
