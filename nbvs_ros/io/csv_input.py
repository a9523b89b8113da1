"""CSV records for the offline analysis.

Accepted layouts (a header row, comma separated, extra columns ignored, '#' comment lines
before the header allowed):

* ``time_s,force_N,indentation_m`` (absolute indentation);
* ``time_s,deflection_soft_V,deflection_hard_V`` (photodiode deflections on the soft sample
  and the hard reference, Eq. 6-7 need the calibration).

Text encoding: UTF-8 (a byte-order mark is allowed) or UTF-16 with a byte-order mark.
Sampling must be uniform (see ``read_csv_record``) and strictly increasing.  Errors are
``CsvInputError`` (an ``AnalysisInputError``) with one line naming the problem and the fix.
"""

from __future__ import annotations

import csv
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..core.identification.analysis import AnalysisInputError

FORCE_COLUMNS = ("time_s", "force_N", "indentation_m")
DEFLECTION_COLUMNS = ("time_s", "deflection_soft_V", "deflection_hard_V")


class CsvInputError(AnalysisInputError):
    """Bad CSV input (one-line message)."""


@dataclass(frozen=True)
class CsvRecord:
    """One record read from CSV.  ``kind`` is 'force_indentation' or 'deflections'.

    Arrays in SI (s, N, m) or V; the ones not in the file are None.
    """

    path: str
    kind: str
    sample_rate_Hz: float
    time_s: NDArray[np.float64]
    force_N: NDArray[np.float64] | None = None
    indentation_m: NDArray[np.float64] | None = None
    deflection_soft_V: NDArray[np.float64] | None = None
    deflection_hard_V: NDArray[np.float64] | None = None

    @property
    def n_samples(self) -> int:
        return int(self.time_s.size)


def _read_text(path: Path) -> list[str]:
    """The file's lines, decoded; one-line ``CsvInputError`` for unreadable or non-text files.

    UTF-8 (with or without a byte-order mark) and UTF-16 with a byte-order mark are read;
    anything else (Latin-1, UTF-16 without BOM, binary data) is refused with the offset of the
    first undecodable byte.
    """
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise CsvInputError(
            f"{path}: cannot read the file ({exc.strerror or exc}): check that it exists and "
            "is readable by this user"
        ) from None
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        enc = "utf-16"
    elif raw.startswith(b"\xef\xbb\xbf"):
        enc = "utf-8-sig"
    else:
        enc = "utf-8"
    try:
        text = raw.decode(enc)
    except UnicodeDecodeError as exc:
        raise CsvInputError(
            f"{path}: not {enc.upper().replace('-SIG', '')} text (byte 0x{raw[exc.start]:02x} "
            f"at offset {exc.start} cannot be decoded): save the record as a UTF-8 CSV file "
            f"with the header {','.join(FORCE_COLUMNS)}"
        ) from None
    if "\x00" in text:
        raise CsvInputError(
            f"{path}: contains NUL characters (a binary file or UTF-16 without a byte-order "
            "mark): save the record as a UTF-8 CSV file"
        )
    return text.splitlines()


def _shown(name: str) -> str:
    """A header name as printed: ``repr`` when it has invisible or non-ASCII characters."""
    return name if name.isascii() and name.isprintable() else repr(name)


def _read_header(path: Path, lines: list[str]) -> tuple[list[str], int]:
    for lineno, line in enumerate(lines, start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        return [c.strip() for c in next(csv.reader([s]))], lineno
    raise CsvInputError(
        f"{path}: no header row found: the first line must name the columns, "
        f"e.g. {','.join(FORCE_COLUMNS)}"
    )


def _parse_rows(path: Path, lines: list[str], header_line: int, ncol: int) -> NDArray[np.float64]:
    """Parse the data rows; on failure report the first bad row (file line number)."""
    body = lines[header_line:]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
            data = np.loadtxt(body, delimiter=",", ndmin=2, comments="#")
        if data.shape[1] == ncol or data.size == 0:
            return data.reshape(-1, ncol)
    except ValueError:
        pass
    rows = []
    for lineno, row in enumerate(csv.reader(lines), start=1):
        if lineno <= header_line or not row or row[0].strip().startswith("#"):
            continue
        if len(row) != ncol:
            raise CsvInputError(
                f"{path}: line {lineno} has {len(row)} fields, the header has "
                f"{ncol}: fix or remove that row"
            )
        try:
            rows.append([float(v) for v in row])
        except ValueError:
            raise CsvInputError(
                f"{path}: line {lineno} has a non-numeric value "
                f"({','.join(row)}): fix or remove that row"
            ) from None
    return np.asarray(rows, dtype=float).reshape(-1, ncol)


def read_csv_record(path: str | Path, jitter_tol: float = 0.2) -> CsvRecord:
    """Read a CSV record (see the module doc) and check its sampling.

    Every time step must be within ``jitter_tol`` sample periods of the mean step (leaves room
    for time stamps rounded to ~1/10 period) and every time stamp within 2 ``jitter_tol`` of
    the least-squares uniform grid; the sample rate is 1 / (fitted step).
    """
    p = Path(path)
    if p.is_dir():
        raise CsvInputError(f"{p} is a directory, not a CSV file")
    if not p.is_file():
        raise CsvInputError(f"{p}: no such file: give the path of a CSV record")
    lines = _read_text(p)
    header, header_line = _read_header(p, lines)
    names = set(header)
    if set(FORCE_COLUMNS) <= names:
        kind, cols = "force_indentation", FORCE_COLUMNS
    elif set(DEFLECTION_COLUMNS) <= names:
        kind, cols = "deflections", DEFLECTION_COLUMNS
    else:
        raise CsvInputError(
            f"{p}: columns found: {','.join(_shown(c) for c in header)}; expected "
            f"{','.join(FORCE_COLUMNS)} or "
            f"{','.join(DEFLECTION_COLUMNS)}: rename the header"
        )
    data = _parse_rows(p, lines, header_line, len(header))
    if data.shape[0] < 2:
        raise CsvInputError(f"{p}: only {data.shape[0]} data rows: the record needs many samples")
    arrays = {c: data[:, header.index(c)] for c in cols}
    first_data_line = header_line + 1  # approximate when comments are interleaved
    for c in cols:
        bad = ~np.isfinite(arrays[c])
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise CsvInputError(
                f"{p}: column {c} is not finite in row {i + 1} (line "
                f"{first_data_line + i}): remove or interpolate that sample"
            )
    t = arrays["time_s"]
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.flatnonzero(dt <= 0)[0]) + 1
        raise CsvInputError(
            f"{p}: time_s is not increasing at row {i + 1} (line "
            f"{first_data_line + i}): sort the rows and remove duplicates"
        )
    n = t.size
    k = np.arange(n)
    step, t0 = np.polyfit(k, t, 1)
    jump = np.abs(dt - step) / step
    dev = np.abs(t - (t0 + step * k)) / step
    if jump.max() > jitter_tol or dev.max() > 2 * jitter_tol:
        i = int(np.argmax(jump)) + 1 if jump.max() > jitter_tol else int(np.argmax(dev))
        raise CsvInputError(
            f"{p}: sampling is not uniform near row {i + 1} (time step {dt[max(i - 1, 0)]:.6g} s "
            f"vs {step:.6g} s, tolerance {jitter_tol} of a period): resample the record "
            "uniformly"
        )
    fs = 1.0 / step
    kw = {c: arrays[c] for c in cols[1:]}
    return CsvRecord(path=str(p), kind=kind, sample_rate_Hz=float(fs), time_s=t, **kw)
