"""Writing records as the CSV files `nbvs analyze` reads (header, then comma-separated rows)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_record_csv(
    path: Path, sample_rate_Hz: float, fmt: str = "%.9e", **columns: np.ndarray
) -> Path:
    """``time_s`` (from the sample rate) and ``columns`` in their order, e.g.
    ``write_record_csv(p, 50e3, force_N=f, indentation_m=h)``; returns ``path``."""
    data = list(columns.values())
    t = np.arange(np.asarray(data[0]).size) / sample_rate_Hz
    np.savetxt(
        path,
        np.c_[(t, *data)],
        delimiter=",",
        fmt=fmt,
        header=",".join(["time_s", *columns]),
        comments="",
    )
    return path
