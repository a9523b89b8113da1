"""HTML building blocks of the report pages: the stylesheet, escaping, number formatting
(engineering notation with standard errors, full precision in ``data-value`` attributes),
tables and key-value rows."""

from __future__ import annotations

import html
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .figures import si_prefix

if TYPE_CHECKING:  # pragma: no cover
    pass


CSS = """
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

MINUS = "\u2212"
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


def is_finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def fmt_sci(x: float | None, digits: int = 4, sci: bool | None = None) -> str:
    """``x`` with ``digits`` significant digits as HTML: positional for 1e-3 <= |x| < 1e4
    (``sci=None``) or when ``sci`` is False, else ``m × 10<sup>e</sup>``; 'NA' for None or
    non-finite.  Minus signs are U+2212."""
    if x is None or not is_finite(x):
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
        return txt.replace("-", MINUS)
    mant, exp = f"{x:.{digits - 1}e}".split("e")
    exp_txt = str(int(exp)).replace("-", MINUS)
    return f"{mant.replace('-', MINUS)} × 10<sup>{exp_txt}</sup>"


def fmt_pm(x: float | None, se: float | None, digits: int = 4, sci: bool | None = None) -> str:
    """``x ± se`` (se with 2 significant digits), or just ``x`` without a finite se."""
    if se is None or not is_finite(se) or x is None or not is_finite(x):
        return fmt_sci(x, digits, sci)
    return f"{fmt_sci(x, digits, sci)} ± {fmt_sci(se, 2, sci)}"


def fmt_quantity(x: float | None, unit: str, digits: int = 4) -> str:
    """``x`` with an engineering prefix on ``unit`` (e.g. 617.3 kPa)."""
    if x is None or not is_finite(x):
        return "NA"
    s, p = si_prefix(x)
    return f"{x * s:.{digits}g} {esc(p + unit)}".replace("-", MINUS)


def num_cell(
    x: float | None,
    se: float | None = None,
    digits: int = 4,
    text: str | None = None,
    sci: bool | None = None,
) -> str:
    """``<td class="num">`` with the formatted value and full-precision data attributes."""
    attrs = ""
    if x is not None and is_finite(x):
        attrs += f' data-value="{float(x)!r}"'
    if se is not None and is_finite(se):
        attrs += f' data-stderr="{float(se)!r}"'
    body = text if text is not None else fmt_pm(x, se, digits, sci)
    return f'<td class="num"{attrs}>{body}</td>'


def html_table(header: Sequence[str], rows: Iterable[str], cls: str = "") -> str:
    head = "".join(f"<th>{h}</th>" for h in header)
    c = f' class="{cls}"' if cls else ""
    return f"<table{c}><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"


def kv_rows(items: Iterable[tuple[str, str]]) -> list[str]:
    """Rows of (key, value) pairs, both already HTML (escape data-derived text first)."""
    return [f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in items]


def flatten(d: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.extend(flatten(v, key + "."))
        else:
            out.append((key, v))
    return out


def value_text(v: Any) -> str:
    if isinstance(v, bool) or v is None:
        return esc(v)
    if isinstance(v, float):
        return esc(f"{v:.6g}")
    if isinstance(v, (list, tuple)):
        return esc(", ".join(f"{x:.6g}" if isinstance(x, float) else str(x) for x in v))
    return esc(v)


# --------------------------------------------------------------------------- sections
