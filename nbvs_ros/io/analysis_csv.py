"""CSV exports of an analysis (``nbvs analyze --export-csv DIR``): the binned compliance
spectrum, E'/E''/tan(delta), the creep compliance J(t) and the relaxation modulus E(t), one
header line of names with SI units, then comma-separated numbers (``nan`` where unknown).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from .out_folder import output_folder_problem

if TYPE_CHECKING:  # pragma: no cover
    from ..core.identification.analysis import AnalysisResult


#: The files ``--export-csv`` writes, in this order.
CSV_FILES = ("spectrum.csv", "rheology.csv", "creep.csv", "relaxation.csv")


def export_problem(folder: Path, force: bool = False) -> str | None:
    """Why ``--export-csv folder`` cannot be written (one line naming the fix), else None
    (:func:`~nbvs_ros.io.out_folder.output_folder_problem` with the four CSV names)."""
    return output_folder_problem("--export-csv", folder, CSV_FILES, force, "CSV files")


def _write_csv(path: Path, columns: Mapping[str, ArrayLike | None]) -> Path:
    """Plain comma-separated table: one header line of names, then rows (nan for missing).

    Written to a hidden temporary next to ``path`` (the caller renames it into place).
    """
    n = max(np.size(v) for v in columns.values() if v is not None)
    cols = [
        np.full(n, np.nan) if v is None else np.asarray(v, dtype=float).ravel()
        for v in columns.values()
    ]
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w", newline="") as fh:
        fh.write(",".join(columns) + "\n")
        for row in zip(*cols, strict=True):
            fh.write(",".join(repr(float(x)) for x in row) + "\n")
    return tmp


def export_csv(result: AnalysisResult, folder: Path) -> list[Path]:
    """Write the spectrum, E'/E''/tan(delta), J(t) and E(t) tables to ``folder`` (SI units).

    One header line of column names with their SI units (``frequency_Hz``, ``time_s``,
    ``storage_modulus_Pa``, ...), then comma-separated rows; ``nan`` where a value is
    unknown (e.g. stderrs of a 'paper' fit).  The four files are written to temporaries and
    renamed into place only when all are complete, so a failure leaves no half-written set.
    Existing files of the same names are replaced (check :func:`export_problem` first).
    Raises OSError when ``folder`` cannot be created or written.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    tmps: list[Path] = []
    try:
        _write_tables(result, folder, tmps)
        done = []
        for tmp in tmps:
            final = tmp.with_name(tmp.name[1 : -len(".tmp")])
            os.replace(tmp, final)
            done.append(final)
        return done
    finally:  # temporaries of a failed write (none left after the renames)
        for name in CSV_FILES:
            (folder / f".{name}.tmp").unlink(missing_ok=True)


def _write_tables(result: AnalysisResult, folder: Path, files: list[Path]) -> None:
    """The four tables as temporaries in ``folder``, appended to ``files`` as written."""
    sp = result.spectrum
    sd = np.sqrt(np.clip(sp.variance, 0.0, None) / 2.0)
    files.append(
        _write_csv(
            folder / "spectrum.csv",
            {
                "frequency_Hz": sp.freq_Hz,
                "storage_compliance_per_Pa": sp.value.real,
                "loss_compliance_per_Pa": -sp.value.imag,
                "storage_compliance_stderr_per_Pa": sd,
                "loss_compliance_stderr_per_Pa": sd,
                "coherence": sp.coherence,
                "n_bins": sp.n_bins,
                "spike": sp.spike.astype(float),
            },
        )
    )
    dm = result.dynamic_moduli()
    files.append(
        _write_csv(
            folder / "rheology.csv",
            {
                "frequency_Hz": dm.frequency_Hz,
                "storage_modulus_Pa": dm.storage_Pa,
                "loss_modulus_Pa": dm.loss_Pa,
                "tan_delta": dm.tan_delta,
                "storage_modulus_stderr_Pa": dm.storage_stderr_Pa,
                "loss_modulus_stderr_Pa": dm.loss_stderr_Pa,
                "tan_delta_stderr": dm.tan_delta_stderr,
            },
        )
    )
    files.append(
        _write_csv(
            folder / "creep.csv",
            {
                "time_s": result.creep_time_s,
                "creep_compliance_per_Pa": result.creep_J_per_Pa,
                "creep_compliance_stderr_per_Pa": result.creep_stderr_per_Pa(),
            },
        )
    )
    rel = result.relaxation()
    files.append(
        _write_csv(
            folder / "relaxation.csv",
            {
                "time_s": result.creep_time_s,
                "relaxation_modulus_Pa": None if rel is None else rel["modulus_Pa"],
                "relaxation_modulus_stderr_Pa": None if rel is None else rel["modulus_stderr_Pa"],
            },
        )
    )
