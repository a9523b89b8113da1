"""``nbvs analyze CSV --indenter cone|flat``: Table II recovered, the indenter in JSON and report.

The CSV records are exact periodic Lee-Radok records of the indenter (``synthetic_record``,
frequency-domain truth) with the paper's Table II material.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from nbvs_ros.commands import analyze
from nbvs_ros.core.model.indenter import Indenter
from nbvs_ros.core.model.rig import TABLE_II_AVERAGE
from nbvs_ros.core.physics.synthetic import synthetic_record
from tests.helpers.records import write_record_csv

REPO = Path(__file__).resolve().parents[2]
FS = 50_000.0
T2 = TABLE_II_AVERAGE


def write_csv(path: Path, ind: Indenter) -> Path:
    p, h = synthetic_record(T2, duration_s=2.0, seed=5, tip=ind)
    return write_record_csv(path, FS, fmt="%.12e", force_N=p, indentation_m=h)


@pytest.fixture(scope="module")
def csvs(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("indenter_csv")
    return {
        "cone": write_csv(d / "cone.csv", Indenter.cone(70.0)),
        "flat": write_csv(d / "flat.csv", Indenter.flat(250e-9)),
    }


def check_moduli(d: dict) -> None:
    assert d["instantaneous_modulus_Pa"] == pytest.approx(T2.instantaneous_modulus_Pa, rel=0.01)
    assert d["relaxed_modulus_Pa"] == pytest.approx(T2.relaxed_modulus_Pa, rel=0.01)


def test_cone_through_the_cli_with_json_and_report(csvs, tmp_path, capsys):
    out = tmp_path / "cone.json"
    argv = [str(csvs["cone"]), "--indenter", "cone", "--half-angle-deg", "70", "--json", str(out)]
    assert analyze.main([*argv, "--report", str(tmp_path / "rep")]) == 0
    assert "indenter: cone, half-angle 70 deg" in capsys.readouterr().out
    d = json.loads(out.read_text())
    check_moduli(d)
    ind = d["indenter"]
    assert ind["kind"] == "cone" and ind["half_angle_deg"] == 70.0 and ind["exponent"] == 2.0
    assert ind["constant"] == pytest.approx(math.pi * 0.75 / (2 * math.tan(math.radians(70))))
    assert ind["poisson_ratio"] == 0.5 and "C1_per_sqrt_m" not in d
    results = json.loads((tmp_path / "rep" / "results.json").read_text())
    assert results["tip"]["kind"] == "cone" and results["tip"]["exponent"] == 2.0
    html = (tmp_path / "rep" / "report.html").read_text()
    assert "half-angle α" in html and "Sneddon" in html


def test_cone_through_the_nbvs_command(csvs, tmp_path):
    out = tmp_path / "cone.json"
    proc = subprocess.run(
        [sys.executable, "-m", "nbvs_ros.cli", "analyze", str(csvs["cone"]), "--indenter", "cone"]
        + ["--half-angle-deg", "70", "--json", str(out), "--no-report"],
        capture_output=True,
        text=True,
        env=dict(os.environ, PYTHONPATH=str(REPO)),
        cwd=tmp_path,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    check_moduli(json.loads(out.read_text()))


def test_flat_punch_through_the_cli(csvs, tmp_path):
    out = tmp_path / "flat.json"
    argv = [str(csvs["flat"]), "--indenter", "flat", "--punch-radius", "250e-9"]
    assert analyze.main([*argv, "--json", str(out), "--no-report"]) == 0
    d = json.loads(out.read_text())
    check_moduli(d)
    assert d["indenter"]["kind"] == "flat" and d["indenter"]["exponent"] == 1.0
    assert d["indenter"]["punch_radius_m"] == 250e-9
    assert d["indenter"]["constant"] == pytest.approx(0.75 / (2 * 250e-9), rel=1e-15)


def test_paraboloid_json_keeps_c1(csvs, tmp_path):
    out = tmp_path / "sphere.json"
    assert analyze.main([str(csvs["cone"]), "--json", str(out), "--no-report"]) == 0
    d = json.loads(out.read_text())
    assert d["indenter"]["kind"] == "paraboloid" and d["indenter"]["radius_m"] == 57e-9
    assert d["C1_per_sqrt_m"] == d["indenter"]["constant"]


@pytest.mark.parametrize(
    ("extra", "pattern"),
    [
        (["--half-angle-deg", "70"], "--half-angle-deg applies to the cone only"),
        (["--indenter", "cone", "--tip-radius", "1e-7"], "--tip-radius applies to the paraboloid"),
        (["--indenter", "flat", "--half-angle-deg", "70"], "--half-angle-deg applies to the cone"),
        (["--indenter", "cone", "--half-angle-deg", "95"], r"(0, 90) deg"),
        (["--indenter", "flat", "--punch-radius", "-1"], "punch radius -1 m is outside"),
    ],
)
def test_bad_indenter_options_are_one_line(csvs, capsys, extra, pattern):
    assert analyze.main([str(csvs["cone"]), "--no-report", *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and pattern in err[0], err


def test_unknown_indenter_is_refused_by_argparse(csvs, capsys):
    with pytest.raises(SystemExit) as exc:
        analyze.main([str(csvs["cone"]), "--indenter", "pyramid"])
    assert exc.value.code == 2
    assert "invalid choice: 'pyramid'" in capsys.readouterr().err
