"""The per-point results table of ``nbvs batch``: ``results.parquet`` and ``results.csv``.

One row per point (a map point or a plain bag), the same columns in both files, in the order
of :func:`table_columns`: the point's identity and place (``map_id``, ``point``, ``ix``,
``iy``, ``x_m``, ``y_m``, ``bag``), ``status`` (``done``, ``failed``, ``not_acquired``) and
``error``, the moduli (Pa) E(0) = 1/J(0) and E(inf) = 1/J0 (paper Eq. 10) with their
statistical and total standard errors, the Prony terms of J(t) = J0 + sum_i J_i exp(-t/tau_i)
(``J0_per_Pa``, ``J1_per_Pa`` ... ``Jn_per_Pa``, ``tau1_s`` ... ``taun_s`` and their
``*_stderr_*``; n = the highest order in the table, NaN past a row's own order), E', E'' (Pa)
and tan(delta) at ``frequency_Hz``, the fit's residual, the warnings and the analysis time.

Units are SI and in the column names.  Missing numbers are NaN (Parquet: null for the
integers ``ix``, ``iy`` and ``order``); CSV writes floats with ``repr`` (round-trips exactly),
``nan`` for NaN and an empty field for a missing integer or text.  pyarrow is imported only
when the Parquet file is written.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

#: The files :func:`write_results` writes.
RESULT_FILES = ("results.parquet", "results.csv")

#: Column -> kind ("str", "int", "float", "bool") of the fixed columns, in table order.
FIXED: dict[str, str] = {
    "map_id": "str",
    "point": "str",
    "ix": "int",
    "iy": "int",
    "x_m": "float",
    "y_m": "float",
    "status": "str",
    "error": "str",
    "instantaneous_modulus_Pa": "float",
    "instantaneous_modulus_stderr_Pa": "float",
    "instantaneous_modulus_total_stderr_Pa": "float",
    "relaxed_modulus_Pa": "float",
    "relaxed_modulus_stderr_Pa": "float",
    "relaxed_modulus_total_stderr_Pa": "float",
    "order": "int",
    "method": "str",
    "J0_per_Pa": "float",
    "J0_stderr_per_Pa": "float",
}
#: Columns after the Prony terms.
TRAILING: dict[str, str] = {
    "frequency_Hz": "float",
    "frequency_in_band": "bool",
    "storage_modulus_Pa": "float",
    "loss_modulus_Pa": "float",
    "tan_delta": "float",
    "tan_delta_stderr": "float",
    "band_low_Hz": "float",
    "band_high_Hz": "float",
    "rms_residual": "float",
    "n_warnings": "int",
    "warning_codes": "str",
    "warnings": "str",
    "bag_warnings": "str",
    "session_id": "str",
    "bag": "str",
    "analysis_s": "float",
}


def prony_columns(order: int) -> dict[str, str]:
    """The Prony-term columns J_i, tau_i (and stderrs) for i = 1..order."""
    cols: dict[str, str] = {}
    for i in range(1, order + 1):
        cols[f"J{i}_per_Pa"] = "float"
        cols[f"J{i}_stderr_per_Pa"] = "float"
    for i in range(1, order + 1):
        cols[f"tau{i}_s"] = "float"
        cols[f"tau{i}_stderr_s"] = "float"
    return cols


def table_columns(rows: Sequence[Mapping[str, object]]) -> dict[str, str]:
    """Column -> kind of the table of ``rows``: fixed, Prony terms up to the highest order."""
    orders = [r.get("order") for r in rows]
    order = max((o for o in orders if isinstance(o, int)), default=0)
    return {**FIXED, **prony_columns(order), **TRAILING}


def _value(kind: str, v: object) -> object:
    if kind == "float":
        return math.nan if v is None else float(v)  # type: ignore[arg-type]
    if kind == "int":
        return None if v is None else int(v)  # type: ignore[call-overload]
    if kind == "bool":
        return None if v is None else bool(v)
    return "" if v is None else str(v)


def table_data(rows: Sequence[Mapping[str, object]]) -> dict[str, list]:
    """Column name -> list of values (typed, missing filled) of ``rows``."""
    cols = table_columns(rows)
    return {name: [_value(kind, r.get(name)) for r in rows] for name, kind in cols.items()}


def write_results(rows: Sequence[Mapping[str, object]], folder: Path) -> list[Path]:
    """Write ``results.parquet`` and ``results.csv`` of ``rows`` to ``folder`` (created).

    Both are written to hidden temporaries and renamed into place when complete.  Raises
    OSError when the folder cannot be written.
    """
    # optional 'batch' extra (parquet export)
    import pyarrow as pa  # noqa: PLC0415
    import pyarrow.parquet as pq  # noqa: PLC0415

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cols = table_columns(rows)
    data = table_data(rows)
    types = {"str": pa.string(), "int": pa.int64(), "float": pa.float64(), "bool": pa.bool_()}
    schema = pa.schema([(name, types[kind]) for name, kind in cols.items()])
    table = pa.Table.from_pydict(data, schema=schema)
    tmp_pq, tmp_csv = folder / ".results.parquet.tmp", folder / ".results.csv.tmp"
    try:
        pq.write_table(table, tmp_pq)
        with tmp_csv.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(cols)
            for i in range(len(rows)):
                w.writerow([_csv_field(data[name][i]) for name in cols])
        os.replace(tmp_pq, folder / RESULT_FILES[0])
        os.replace(tmp_csv, folder / RESULT_FILES[1])
    finally:
        tmp_pq.unlink(missing_ok=True)
        tmp_csv.unlink(missing_ok=True)
    return [folder / n for n in RESULT_FILES]


def _csv_field(v: object) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def read_csv_results(path: Path) -> list[dict[str, str]]:
    """The rows of a ``results.csv`` as dicts of strings (for tools and tests)."""
    with Path(path).open(newline="") as fh:
        return list(csv.DictReader(fh))
