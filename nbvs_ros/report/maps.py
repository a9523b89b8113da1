"""Map images and the HTML map report of ``nbvs batch`` (one per map directory).

A map is a grid of ``nx`` x ``ny`` points, point (ix, iy) at x = x0 + ix * step,
y = y0 + iy * step (m).  :func:`grid_values` puts one column of the results table on that
grid (NaN where a point has no value: not acquired, failed, or outside the grid);
:func:`map_figure` draws it (one cell per point, failed points blank, the colour scale in SI
units with an engineering prefix); :func:`build_map_report` writes the instantaneous and
relaxed modulus maps, the tan(delta) map at the chosen frequency and ``report.html`` with
the per-point table.  Drawing only: the numbers are the table's (``nbvs analyze`` of each
bag).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from .figures import new_figure, si_prefix, styled
from .html import figures_section, page
from .html_format import FigureEntry, esc, fmt_pm, fmt_sci, html_table

DPI = 110


@dataclass(frozen=True)
class MapGrid:
    """Where a map's points are: ``nx`` x ``ny`` points, ``step_m`` apart, first at origin."""

    map_id: str
    nx: int
    ny: int
    step_m: float
    origin_m: tuple[float, float] = (0.0, 0.0)
    source: str = ""  # the map directory
    extra: dict = field(default_factory=dict, compare=False)

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(left, right, bottom, top) of the cells around the points (imshow extent, m)."""
        s = self.step_m if self.step_m > 0 else 1.0
        x0, y0 = self.origin_m
        return (x0 - s / 2, x0 + (self.nx - 0.5) * s, y0 - s / 2, y0 + (self.ny - 0.5) * s)


def grid_values(rows: Sequence[Mapping[str, Any]], key: str, grid: MapGrid) -> NDArray[np.float64]:
    """``rows[key]`` on the grid, shape (ny, nx), indexed [iy, ix]; NaN where missing."""
    out = np.full((grid.ny, grid.nx), np.nan)
    for r in rows:
        ix, iy, v = r.get("ix"), r.get("iy"), r.get(key)
        if not isinstance(ix, int) or not isinstance(iy, int) or r.get("status") != "done":
            continue
        if 0 <= ix < grid.nx and 0 <= iy < grid.ny and isinstance(v, (int, float)):
            out[iy, ix] = float(v)
    return out


@styled
def map_figure(
    values: NDArray[np.float64], grid: MapGrid, title: str, unit: str, cmap: str = "viridis"
) -> Figure:
    """One map: ``values`` [iy, ix] as cells over x, y (µm), colour bar in ``unit``."""
    fig = new_figure(5.6, 4.6)
    ax = fig.add_subplot()
    finite = values[np.isfinite(values)]
    scale, prefix = si_prefix(finite) if unit else (1.0, "")
    left, right, bottom, top = grid.extent_m
    xs, xp = si_prefix([left, right, bottom, top])
    img = np.ma.masked_invalid(values * scale)
    cm = mpl.colormaps[cmap].with_extremes(bad="0.85")
    im = ax.imshow(
        img,
        origin="lower",
        extent=(left * xs, right * xs, bottom * xs, top * xs),
        cmap=cm,
        interpolation="nearest",
        aspect="equal",
    )
    ax.set_xlabel(f"x ({xp}m)")
    ax.set_ylabel(f"y ({xp}m)")
    n_missing = int(values.size - finite.size)
    ax.grid(False)
    ax.set_title(title + (f"\n{n_missing} point(s) without a value (grey)" if n_missing else ""))
    cb = fig.colorbar(im, ax=ax)
    cb.set_label(f"{prefix}{unit}" if unit else "dimensionless")
    return fig


#: (table column, title, unit, file stem) of the map images.
MAP_IMAGES = (
    ("instantaneous_modulus_Pa", "Instantaneous modulus E(0) = 1/J(0)", "Pa", "map_E0"),
    ("relaxed_modulus_Pa", "Relaxed modulus E(inf) = 1/J0", "Pa", "map_Einf"),
    ("tan_delta", "tan(delta)", "", "map_tan_delta"),
)


def build_map_report(
    grid: MapGrid,
    rows: Sequence[Mapping[str, Any]],
    folder: str | Path,
    frequency_Hz: float,
) -> Path:
    """Write the map PNGs and ``report.html`` of one map to ``folder``; the page's path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    figures = []
    for key, title, unit, stem in MAP_IMAGES:
        if key == "tan_delta":
            title = f"tan(delta) at {frequency_Hz:g} Hz"
        fig = map_figure(grid_values(rows, key, grid), grid, f"{grid.map_id}: {title}", unit)
        fig.savefig(folder / f"{stem}.png", dpi=DPI, metadata={"Software": None})
        fig.clear()
        figures.append(
            FigureEntry(
                f"{stem}.png",
                title,
                f"one cell per point (ix, iy) of the {grid.nx} x {grid.ny} grid, "
                f"step {grid.step_m:g} m; grey: no value (not acquired or failed).",
            )
        )
    page = folder / "report.html"
    page.write_text(render_map_report(grid, rows, figures, frequency_Hz), encoding="utf-8")
    return page


def render_map_report(
    grid: MapGrid,
    rows: Sequence[Mapping[str, Any]],
    figures: Sequence[FigureEntry],
    frequency_Hz: float,
) -> str:
    """The map report page: summary, the map images, the per-point table."""
    done = [r for r in rows if r.get("status") == "done"]
    failed = [r for r in rows if r.get("status") == "failed"]
    other = len(rows) - len(done) - len(failed)
    body = [
        f"<h1>Map {esc(grid.map_id)}</h1>",
        f'<p class="muted">{esc(grid.source)}: {grid.nx} x {grid.ny} points, step '
        f"{fmt_sci(grid.step_m)} m, origin ({fmt_sci(grid.origin_m[0])}, "
        f"{fmt_sci(grid.origin_m[1])}) m; {len(done)} analysed, {len(failed)} failed"
        + (f", {other} not acquired" if other else "")
        + f"; tan(delta) at {frequency_Hz:g} Hz.</p>",
    ]
    for stat, median_key in (
        ("E(0)", "instantaneous_modulus_Pa"),
        ("E(inf)", "relaxed_modulus_Pa"),
    ):
        vals = [float(r[median_key]) for r in done if _finite(r.get(median_key))]
        if vals:
            body.append(
                f"<p>{stat}: median {fmt_sci(float(np.median(vals)))} Pa, range "
                f"{fmt_sci(min(vals))} to {fmt_sci(max(vals))} Pa over {len(vals)} points.</p>"
            )
    if failed:
        items = "".join(
            f"<li><code>{esc(r.get('point'))}</code>: {esc(r.get('error'))}</li>" for r in failed
        )
        body.append(f'<div class="warn"><b>Failed points ({len(failed)})</b><ul>{items}</ul></div>')
    body.append("<h2>Maps</h2>")
    body.append(figures_section(figures))
    body.append("<h2>Points</h2>")
    header = [
        "point",
        "ix",
        "iy",
        "x (m)",
        "y (m)",
        "status",
        "E(0) (Pa)",
        "E(inf) (Pa)",
        f"tan(delta) at {frequency_Hz:g} Hz",
        "order",
        "warnings",
    ]
    trs = []
    for r in rows:
        trs.append(
            "<tr>"
            f"<td>{esc(r.get('point'))}</td><td>{esc(_txt(r.get('ix')))}</td>"
            f"<td>{esc(_txt(r.get('iy')))}</td>"
            f'<td class="num">{fmt_sci(r.get("x_m"))}</td>'
            f'<td class="num">{fmt_sci(r.get("y_m"))}</td>'
            f"<td>{esc(r.get('status'))}</td>"
            f'<td class="num">{fmt_pm(r.get("instantaneous_modulus_Pa"), r.get("instantaneous_modulus_stderr_Pa"))}</td>'  # noqa: E501
            f'<td class="num">{fmt_pm(r.get("relaxed_modulus_Pa"), r.get("relaxed_modulus_stderr_Pa"))}</td>'  # noqa: E501
            f'<td class="num">{fmt_pm(r.get("tan_delta"), r.get("tan_delta_stderr"))}</td>'
            f"<td>{esc(_txt(r.get('order')))}</td>"
            f"<td>{esc(r.get('warning_codes') or r.get('error') or '')}</td>"
            "</tr>"
        )
    body.append(html_table(header, trs))
    return page(f"nbvs map {grid.map_id}", "".join(body))


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _txt(x: Any) -> str:
    return "" if x is None else str(x)
