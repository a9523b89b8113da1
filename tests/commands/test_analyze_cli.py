"""``nbvs analyze`` command: table, JSON, and one-line errors with exit status 2."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from nbvs_ros.commands import analyze
from nbvs_ros.core.model.rig import TABLE_II_AVERAGE, Calibration
from tests.core.test_compliance import FS, make_deflections, make_record
from tests.helpers.records import write_record_csv

REPO = Path(__file__).resolve().parents[2]
T2 = TABLE_II_AVERAGE


@pytest.fixture(scope="module")
def csv_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("csv")
    p, h = make_record(duration_s=2.0, seed=5)
    write_record_csv(d / "force.csv", FS, force_N=p, indentation_m=h)
    ds, dh = make_deflections(p, h, Calibration(), seed=6)
    write_record_csv(d / "defl.csv", FS, deflection_soft_V=ds, deflection_hard_V=dh)
    return d


def test_register_builds_subcommand(csv_dir, tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="nbvs")
    sub = parser.add_subparsers(dest="command")
    analyze.register(sub)
    out = tmp_path / "r.json"
    args = parser.parse_args(
        [
            "analyze",
            str(csv_dir / "force.csv"),
            "--json",
            str(out),
            "--report",
            str(tmp_path / "rep"),
        ]
    )
    assert args.func is analyze.run
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert "Real Part" in text and "Imag. Part" in text and "Average" in text
    assert "tau4 (s)" in text and "instantaneous modulus" in text and "relaxed modulus" in text
    d = json.loads(out.read_text())
    assert d["order"] == 4
    pr = d["prony"]
    assert set(pr) >= {"J0", "J", "tau", "J_stderr", "tau_stderr"}
    assert pr["tau"] == sorted(pr["tau"])
    np.testing.assert_allclose(pr["tau"], T2.tau_s, rtol=1e-3)
    assert d["instantaneous_modulus_Pa"] == pytest.approx(T2.instantaneous_modulus_Pa, rel=1e-3)
    assert d["relaxed_modulus_Pa"] == pytest.approx(T2.relaxed_modulus_Pa, rel=1e-3)
    # The automatic report of a CSV record: analysis figures and tables, no MIIC runs.
    assert d["report"] == str(tmp_path / "rep" / "report.html")
    files = {p.name for p in (tmp_path / "rep").iterdir()}
    assert {
        "report.html",
        "results.json",
        "compliance.png",
        "prony_fit.png",
        "creep.png",
    } <= files and "tracking.png" not in files
    html = (tmp_path / "rep" / "report.html").read_text()
    assert repr(d["prony"]["J0"]) in html  # the table cell carries the full-precision value


def test_deflection_csv_with_calibration(csv_dir, capsys):
    rc = analyze.main(
        [
            str(csv_dir / "defl.csv"),
            "--spring-constant",
            "0.065",
            "--sensitivity",
            "85e-9",
            "--order",
            "4",
            "--method",
            "paper",
            "--no-report",
        ]
    )
    assert rc == 0
    assert "method paper" in capsys.readouterr().out


def test_deflection_csv_needs_calibration(csv_dir, capsys):
    rc = analyze.main([str(csv_dir / "defl.csv"), "--sensitivity", "85e-9"])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "--spring-constant" in err[0]


@pytest.mark.parametrize(
    ("extra", "pattern"),
    [
        (["--tip-radius", "-1"], "tip radius -1 m is outside the AFM range"),
        (["--order", "0"], "order must be an integer"),
        (["--cutoff", "40000"], "Nyquist"),
    ],
)
def test_bad_options(csv_dir, capsys, extra, pattern):
    assert analyze.main([str(csv_dir / "force.csv"), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and pattern in err[0]


def test_directory_that_is_not_a_bag(tmp_path, capsys):
    assert analyze.main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and str(tmp_path) in err


def test_module_entry_point_bad_file(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,force\n0,1\n")
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run(
        [sys.executable, "-m", "nbvs_ros.commands.analyze", str(bad)],
        capture_output=True,
        text=True,
        env=env,
        cwd=REPO,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "columns found" in lines[0]
