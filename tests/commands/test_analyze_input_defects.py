"""``nbvs analyze FILE`` (in this process, ``cli.main``, its Python warnings shown as a process
prints them): every observed input defect is one error line (rc 2) or a coded warning line,
never a traceback.

Truths: exact periodic Lee-Radok records (core/physics/synthetic.py) and their known h/R, units and
lengths; the byte layouts of the encodings.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from nbvs_ros.core.physics.synthetic import synthetic_record
from tests.helpers.session_fixtures import run_nbvs

FS = 50_000.0
HEADER = "time_s,force_N,indentation_m"


def csv_text(p, h) -> str:
    t = np.arange(p.size) / FS
    rows = (f"{a:.9e},{b:.9e},{c:.9e}" for a, b, c in zip(t, p, h, strict=True))
    return HEADER + "\n" + "\n".join(rows) + "\n"


@pytest.fixture(scope="module")
def rec():
    return synthetic_record(duration_s=1.0, seed=7)


@pytest.fixture(scope="module")
def good_text(rec):
    return csv_text(*rec)


def nbvs(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return run_nbvs(["analyze", *args], cwd)


def one_error(proc: subprocess.CompletedProcess, *needles: str) -> str:
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr and "Warning" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


# --------------------------------------------------------------------------- file errors


@pytest.mark.parametrize(
    ("name", "payload", "needle"),
    [
        ("random.csv", bytes(range(128, 256)) * 30, "not UTF-8 text"),
        ("latin1.csv", b"time_s,force_N,indentation_m,note \xb5\n0,1,1,2\n", "byte 0xb5"),
    ],
)
def test_undecodable_file_is_one_line_naming_file_and_fix(tmp_path, name, payload, needle):
    path = tmp_path / name
    path.write_bytes(payload)
    one_error(nbvs(tmp_path, str(path), "--no-report"), str(path), needle, "save the record")


@pytest.mark.parametrize(
    ("name", "encode"),
    [
        ("bom8.csv", lambda s: b"\xef\xbb\xbf" + s.encode("utf-8")),
        ("utf16.csv", lambda s: s.encode("utf-16")),
    ],
)
def test_bom_files_are_read(tmp_path, good_text, name, encode):
    path = tmp_path / name
    path.write_bytes(encode(good_text))
    proc = nbvs(tmp_path, str(path), "--no-report")
    assert proc.returncode == 0, proc.stderr
    assert "relaxed modulus 1/J(inf):       0.1098 MPa" in proc.stdout  # Table II: 1/J0


def test_path_whose_parent_is_a_file(tmp_path):
    (tmp_path / "plain").write_text("x")
    path = tmp_path / "plain" / "r.csv"
    one_error(nbvs(tmp_path, str(path), "--no-report"), str(path), "no such file")


def test_huge_values_refused(tmp_path, rec):
    p, h = rec
    path = tmp_path / "huge.csv"
    path.write_text(csv_text(np.full(p.size, 1e300), h))
    one_error(nbvs(tmp_path, str(path), "--no-report"), str(path), "beyond 1e+30", "units")


def test_all_zero_indentation_refused(tmp_path, rec):
    p, h = rec
    path = tmp_path / "zero.csv"
    path.write_text(csv_text(p, 0 * h))
    one_error(nbvs(tmp_path, str(path), "--no-report"), str(path), "indentation is 0")


def test_constant_force_refused(tmp_path, rec):
    p, h = rec
    path = tmp_path / "const.csv"
    path.write_text(csv_text(np.full(p.size, 3e-9), h))
    one_error(nbvs(tmp_path, str(path), "--no-report"), str(path), "force is constant")


def test_report_pointing_at_a_file(tmp_path, good_text):
    path = tmp_path / "r.csv"
    path.write_text(good_text)
    (tmp_path / "taken").write_text("x")
    one_error(nbvs(tmp_path, str(path), "--report", "taken"), "taken is a file, not a folder")


def test_report_in_an_unwritable_place(tmp_path, good_text):
    path = tmp_path / "r.csv"
    path.write_text(good_text)
    (tmp_path / "plain").write_text("x")
    one_error(
        nbvs(tmp_path, str(path), "--report", str(tmp_path / "plain" / "rep")),
        "cannot write the report",
        "--no-report",
    )


@pytest.mark.parametrize("radius", ["inf", "1"])
def test_tip_radius_outside_afm_range(tmp_path, good_text, radius):
    path = tmp_path / "r.csv"
    path.write_text(good_text)
    one_error(
        nbvs(tmp_path, str(path), "--tip-radius", radius, "--no-report"),
        "outside the AFM range 1e-09-0.0001 m",
    )


def test_reports_of_same_named_csvs_do_not_collide(tmp_path, good_text):
    pages = []
    for sub in ("a", "b"):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / "run.csv").write_text(good_text)
        proc = nbvs(tmp_path, str(Path(sub) / "run.csv"))
        assert proc.returncode == 0, proc.stderr
        (line,) = [x for x in proc.stdout.splitlines() if x.startswith("report: ")]
        pages.append(Path(line.split(": ", 1)[1]))
    assert pages[0] != pages[1] and all(p.is_file() for p in pages)
    assert {p.parent.parent for p in pages} == {(tmp_path / "reports").resolve()}
    assert all(p.parent.name.startswith("run-") for p in pages)


# --------------------------------------------------------------------------- warnings


def test_warnings_in_json_table_report(tmp_path, good_text, rec):
    _, h = rec
    path = tmp_path / "r.csv"
    path.write_text(good_text)
    proc = nbvs(tmp_path, str(path), "--json", "out.json", "--report", "rep")
    assert proc.returncode == 0, proc.stderr
    ratio = h.mean() / 57e-9
    lines = [x for x in proc.stdout.splitlines() if x.startswith("warning: ")]
    assert lines == [x for x in lines if x.startswith("warning: [")]  # coded lines
    assert any(
        x.startswith("warning: [hertz_large_indentation] ") and f"h/R = {ratio:.2g}" in x
        for x in lines
    )
    d = json.loads((tmp_path / "out.json").read_text())
    assert all(set(w) == {"code", "message"} for w in d["warnings"])
    assert "hertz_large_indentation" in [w["code"] for w in d["warnings"]]
    res = json.loads((tmp_path / "rep" / "results.json").read_text())
    assert res["warnings"] == d["warnings"]
    page = (tmp_path / "rep" / "report.html").read_text()
    box = page.index('id="warnings"')
    assert box < page.index("<h2>")  # above every section
    assert "hertz_large_indentation" in page[box : page.index("</div>", box)]


@pytest.mark.parametrize(
    ("scale_p", "scale_h", "needle"),
    [(1e9, 1.0, "nN written as N"), (1.0, 1e9, "nm written as m")],
)
def test_unit_slips_warn(tmp_path, rec, scale_p, scale_h, needle):
    p, h = rec
    path = tmp_path / "u.csv"
    path.write_text(csv_text(p * scale_p, h * scale_h))
    proc = nbvs(tmp_path, str(path), "--no-report", "--order", "4")
    assert proc.returncode == 0, proc.stderr
    assert any(
        x.startswith("warning: [implausible_units] ") and needle in x
        for x in proc.stdout.splitlines()
    ), proc.stdout


def test_short_record_warns_and_caps_order(tmp_path):
    p, h = synthetic_record(duration_s=0.01, seed=2)
    path = tmp_path / "short.csv"
    path.write_text(csv_text(p, h))
    proc = nbvs(tmp_path, str(path), "--no-report", "--json", "s.json")
    assert proc.returncode == 0, proc.stderr
    assert "warning: [record_too_short] " in proc.stdout
    d = json.loads((tmp_path / "s.json").read_text())
    assert d["order"] <= 2 and "record_too_short" in [w["code"] for w in d["warnings"]]
