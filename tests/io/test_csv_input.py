"""CSV record reader: layouts, sampling checks and one-line error messages."""

from __future__ import annotations

import numpy as np
import pytest

from nbvs_ros.core.identification.analysis import AnalysisInputError
from nbvs_ros.io.csv_input import CsvInputError, read_csv_record

FS = 50_000.0


def write(path, header, cols, fmt="%.9g", t_fmt="%.6f"):
    with open(path, "w") as fh:
        fh.write(header + "\n")
        for row in zip(*cols, strict=True):
            fh.write(",".join([t_fmt % row[0]] + [fmt % v for v in row[1:]]) + "\n")
    return path


@pytest.fixture
def t():
    return np.arange(1000) / FS


def test_force_indentation_layout(tmp_path, t):
    f, h = 3e-9 + 0 * t, 1.5e-7 + 1e-9 * np.sin(t)
    path = write(tmp_path / "r.csv", "time_s,force_N,indentation_m", [t, f, h])
    rec = read_csv_record(path)
    assert rec.kind == "force_indentation" and rec.n_samples == 1000
    assert rec.sample_rate_Hz == pytest.approx(FS, rel=1e-6)  # 1 us rounding of time stamps
    np.testing.assert_allclose(rec.indentation_m, h, rtol=1e-8)
    assert rec.deflection_soft_V is None


def test_deflection_layout_any_column_order_and_comments(tmp_path, t):
    path = tmp_path / "d.csv"
    with open(path, "w") as fh:
        fh.write("# exported by another instrument\n")
        fh.write("deflection_hard_V, time_s, deflection_soft_V, extra\n")
        for ti in t:
            fh.write(f"0.9,{ti:.7f},0.5,1\n")
    rec = read_csv_record(path)
    assert rec.kind == "deflections"
    assert np.all(rec.deflection_soft_V == 0.5) and np.all(rec.deflection_hard_V == 0.9)
    assert rec.force_N is None


def test_missing_columns_named(tmp_path, t):
    path = write(tmp_path / "m.csv", "time_s,force_N,depth_m", [t, t, t])
    with pytest.raises(CsvInputError) as info:
        read_csv_record(path)
    msg = str(info.value)
    assert "columns found: time_s,force_N,depth_m" in msg
    assert "expected time_s,force_N,indentation_m or time_s,deflection_soft_V," in msg
    assert "\n" not in msg and isinstance(info.value, AnalysisInputError)


def test_nan_row_reported(tmp_path, t):
    f = np.ones_like(t)
    f[41] = np.nan
    path = write(tmp_path / "n.csv", "time_s,force_N,indentation_m", [t, f, f])
    with pytest.raises(CsvInputError, match=r"column force_N is not finite in row 42 \(line 43\)"):
        read_csv_record(path)


def test_non_numeric_and_short_rows(tmp_path, t):
    path = write(tmp_path / "x.csv", "time_s,force_N,indentation_m", [t, t, t])
    lines = path.read_text().splitlines()
    lines[10] = "0.0002,abc,1"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(CsvInputError, match="line 11 has a non-numeric value"):
        read_csv_record(path)
    lines[10] = "0.0002,1"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(CsvInputError, match="line 11 has 2 fields, the header has 3"):
        read_csv_record(path)


def test_time_must_increase(tmp_path, t):
    t2 = t.copy()
    t2[[100, 101]] = t2[[101, 100]]
    path = write(tmp_path / "t.csv", "time_s,force_N,indentation_m", [t2, t, t])
    with pytest.raises(CsvInputError, match="time_s is not increasing at row 102"):
        read_csv_record(path)


def test_non_uniform_sampling(tmp_path, t):
    t2 = t.copy()
    t2[500:] += 0.5 / FS  # a half-sample jump
    path = write(tmp_path / "u.csv", "time_s,force_N,indentation_m", [t2, t, t], t_fmt="%.9f")
    with pytest.raises(CsvInputError, match="sampling is not uniform"):
        read_csv_record(path)


def test_missing_file_directory_and_empty(tmp_path):
    with pytest.raises(CsvInputError, match="no such file"):
        read_csv_record(tmp_path / "nope.csv")
    with pytest.raises(CsvInputError, match="is a directory"):
        read_csv_record(tmp_path)
    (tmp_path / "e.csv").write_text("")
    with pytest.raises(CsvInputError, match="no header row"):
        read_csv_record(tmp_path / "e.csv")


# --------------------------------------------------------------------------- encodings, access


def _text(t):
    f, h = 3e-9 + 1e-10 * np.sin(2 * np.pi * 100 * t), 1.5e-7 + 1e-9 * np.cos(2 * np.pi * 100 * t)
    lines = ["time_s,force_N,indentation_m"] + [
        f"{a:.6f},{b:.9g},{c:.9g}" for a, b, c in zip(t, f, h, strict=True)
    ]
    return "\n".join(lines) + "\n", f, h


@pytest.mark.parametrize(
    ("name", "encode"),
    [
        ("utf8_bom", lambda s: b"\xef\xbb\xbf" + s.encode("utf-8")),
        ("utf16_le_bom", lambda s: s.encode("utf-16")),  # Python writes a BOM
        ("utf16_be_bom", lambda s: b"\xfe\xff" + s.encode("utf-16-be")),
    ],
)
def test_bom_encodings_read_like_plain_utf8(tmp_path, t, name, encode):
    text, f, h = _text(t)
    path = tmp_path / f"{name}.csv"
    path.write_bytes(encode(text))
    rec = read_csv_record(path)
    np.testing.assert_allclose(rec.force_N, f, rtol=1e-8)
    np.testing.assert_allclose(rec.indentation_m, h, rtol=1e-8)
    assert rec.sample_rate_Hz == pytest.approx(FS, rel=1e-6)


@pytest.mark.parametrize(
    ("name", "data", "pattern"),
    [
        ("latin1", "time_s,force_N,indentation_m,note µ\n0,1,1,x\n".encode("latin-1"), "0xb5"),
        ("random", bytes(np.random.default_rng(0).integers(128, 256, 4000, dtype=np.uint8)), "0x"),
        ("utf16_no_bom", "time_s,force_N\n".encode("utf-16-le"), "NUL"),
    ],
)
def test_undecodable_files_refused_in_one_line(tmp_path, name, data, pattern):
    path = tmp_path / f"{name}.csv"
    path.write_bytes(data)
    with pytest.raises(CsvInputError) as ei:
        read_csv_record(path)
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith(str(path)) and pattern in msg
    assert "UTF-8" in msg  # the fix


def test_unreadable_file_refused(tmp_path, t, monkeypatch):
    # tests run as root (chmod cannot make a file unreadable): the read itself fails
    text, _, _ = _text(t)
    path = tmp_path / "locked.csv"
    path.write_text(text)

    def denied(self):
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(type(path), "read_bytes", denied)
    with pytest.raises(CsvInputError, match="cannot read the file .Permission denied."):
        read_csv_record(path)


def test_path_under_a_file_is_no_such_file(tmp_path):
    (tmp_path / "plain").write_text("x")
    with pytest.raises(CsvInputError, match="no such file"):
        read_csv_record(tmp_path / "plain" / "r.csv")


def test_invisible_header_characters_are_shown(tmp_path, t):
    text, _, _ = _text(t)
    path = tmp_path / "zw.csv"
    path.write_text("\u200b" + text)  # a zero-width space before the header
    with pytest.raises(CsvInputError, match=r"columns found: '\\u200btime_s'"):
        read_csv_record(path)
