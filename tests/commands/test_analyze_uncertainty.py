"""``nbvs analyze`` uncertainty budget: stderr flags, JSON keys, one-line errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from nbvs_ros.commands import analyze
from nbvs_ros.core.model.rig import Calibration
from tests.core.test_compliance import FS, make_deflections, make_record
from tests.helpers.records import write_record_csv

CAL = Calibration()


@pytest.fixture(scope="module")
def defl_csv(tmp_path_factory):
    d = tmp_path_factory.mktemp("csv")
    p, h = make_record(duration_s=1.0, seed=5)
    ds, dh = make_deflections(p, h, CAL, seed=6)
    write_record_csv(d / "defl.csv", FS, deflection_soft_V=ds, deflection_hard_V=dh)
    write_record_csv(d / "force.csv", FS, force_N=p, indentation_m=h)
    return d


BASE = ["--order", "3", "--no-report", "--spring-constant", "0.065", "--sensitivity", "85e-9"]


def _run(csv, tmp_path, *extra):
    out = tmp_path / "r.json"
    rc = analyze.main([str(csv), *BASE, "--json", str(out), *extra])
    assert rc == 0
    return json.loads(out.read_text())


def test_budget_keys_and_closed_form(defl_csv, tmp_path, capsys):
    plain = _run(defl_csv / "defl.csv", tmp_path)
    d = _run(
        defl_csv / "defl.csv",
        tmp_path,
        "--spring-constant-stderr",
        "0.0065",
        "--sensitivity-stderr",
        "4.25e-9",
        "--tip-radius-stderr",
        "5.7e-9",
        "--poisson-stderr",
        "0",
    )
    text = capsys.readouterr().out
    assert "cal. s.e." in text and "stat / calibration / total" in text
    # statistical keys unchanged by the budget
    for key in ("instantaneous_modulus_stderr_Pa", "relaxed_modulus_stderr_Pa"):
        assert d[key] == plain[key] is not None
    # closed form: K_t 10 %, C_t 5 % times (m - 1) = 1/2, R 10 % times 1/2, nu exact
    rel = math.sqrt(0.1**2 + 0.025**2 + 0.05**2)
    assert d["uncertainty"]["relative_calibration_stderr"] == pytest.approx(rel, rel=1e-9)
    assert d["uncertainty"]["unknown_sources"] == []
    for e in ("instantaneous", "relaxed"):
        val, stat = d[f"{e}_modulus_Pa"], d[f"{e}_modulus_stderr_Pa"]
        cal = d[f"{e}_modulus_calibration_stderr_Pa"]
        assert cal == pytest.approx(rel * val, rel=1e-9)
        assert d[f"{e}_modulus_total_stderr_Pa"] == pytest.approx(math.hypot(stat, cal))
    pr = d["prony"]
    assert pr["J0_calibration_stderr"] == pytest.approx(rel * pr["J0"], rel=1e-9)
    assert pr["tau_calibration_stderr"] == [0.0, 0.0, 0.0]
    np.testing.assert_allclose(
        pr["J_total_stderr"], np.hypot(pr["J_stderr"], rel * np.abs(pr["J"]))
    )
    assert d["J0_dc_per_Pa"] > 0 and d["J0_dc_stderr_per_Pa"] > 0
    # without stderrs: calibration 0, every source named unknown
    assert plain["relaxed_modulus_calibration_stderr_Pa"] == 0.0
    assert len(plain["uncertainty"]["unknown_sources"]) == 4


@pytest.mark.parametrize(
    "flag,value",
    [
        ("--spring-constant-stderr", "-1"),
        ("--sensitivity-stderr", "nan"),
        ("--tip-radius-stderr", "inf"),
        ("--poisson-stderr", "abc"),
    ],
)
def test_bad_stderr_is_one_line_error(defl_csv, flag, value, capsys):
    with pytest.raises(SystemExit) as exc:
        analyze.main([str(defl_csv / "defl.csv"), *BASE, flag, value])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "Traceback" not in "\n".join(err)
    assert flag in err[-1] and "standard error" in err[-1]


def test_force_csv_needs_nominal_for_calibration_stderr(defl_csv, capsys):
    rc = analyze.main(
        [str(defl_csv / "force.csv"), "--no-report", "--spring-constant-stderr", "0.001"]
    )
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "--spring-constant" in err[0]
