"""Rheology outputs of a real ``nbvs demo`` (the session-scoped demo_run fixture): the session
JSON's rheology/relaxation blocks against closed forms (tests/helpers/rheology_truth.py) of
the fitted series printed in the same JSON and of the simulated sample; ``nbvs analyze BAG
--export-csv`` on the demo's bag (in this process, ``cli.main``); the report's Rheology
section."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from nbvs_ros.launch import default_config_dir
from tests.helpers import rheology_truth as truth
from tests.helpers.session_fixtures import run_cli

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _errors(out: dict, J0: float, J: list[float], tau: list[float]) -> dict[str, float]:
    rh, rel = out["rheology"], out["relaxation"]
    E = truth.complex_modulus(J0, J, tau, np.asarray(rh["frequency_Hz"]))
    Et = truth.relaxation_modulus(J0, J, tau, np.asarray(rel["time_s"]))
    return {
        "storage": truth.max_rel_error(rh["storage_modulus_Pa"], E.real),
        "loss": truth.max_rel_error(rh["loss_modulus_Pa"], E.imag),
        "tan_delta": truth.max_rel_error(rh["tan_delta"], E.imag / E.real),
        "relaxation": truth.max_rel_error(rel["modulus_Pa"], Et),
    }


def test_session_json_blocks_match_its_fitted_series(demo_run) -> None:
    _work, result, _bag, _report = demo_run
    rh, rel = result["rheology"], result["relaxation"]
    p = result["prony"]
    f = np.asarray(rh["frequency_Hz"])
    assert f.size == 40 and np.all(np.diff(np.log(f)) > 0) and f[0] > 0
    assert len(rel["time_s"]) == len(rel["modulus_Pa"]) and rel["time_s"][0] == 0
    err = _errors(result, p["J0"], p["J"], p["tau"])
    print("demo JSON vs its fitted series:", err)
    assert all(v < 1e-6 for v in err.values()), err  # the same series, to rounding
    pr = rel["prony"]
    assert pr["E_inf_Pa"] == pytest.approx(1 / p["J0"], rel=1e-12)
    assert len(pr["E_Pa"]) == len(pr["rho_s"]) == result["order"]
    assert pr["E_inf_Pa"] + sum(pr["E_Pa"]) == pytest.approx(
        result["instantaneous_modulus_Pa"], rel=1e-9
    )
    # The PronySeries message has no parameter correlations: no stderr arrays, and why.
    for block in (rh, rel):
        assert block["stderr_basis"] == "unavailable" and "correlations" in block["stderr_note"]
        assert block["calibration_relative_stderr"] == result["calibration_relative_stderr"]
    assert rh["storage_modulus_stderr_Pa"] is None and rel["modulus_stderr_Pa"] is None


def test_session_json_blocks_near_the_simulated_sample(demo_run) -> None:
    _work, result, _bag, _report = demo_run
    cfg = yaml.safe_load((default_config_dir() / "sim_plant.yaml").read_text())
    par = cfg["sim_plant"]["ros__parameters"]
    err = _errors(result, par["prony_j0_per_pa"], par["prony_j_per_pa"], par["prony_tau_s"])
    print("demo JSON vs the simulated sample:", err)
    assert all(v < 0.03 for v in err.values()), err


def test_analyze_demo_bag_export_equals_the_session_blocks(demo_run, tmp_path: Path) -> None:
    _work, result, bag, _report = demo_run
    r = run_cli(
        ["analyze", str(bag), "--export-csv", "csv", "--json", "a.json", "--no-report"], tmp_path
    )
    assert r.code == 0, r.output()
    out = r.json("a.json")
    assert out["live_reproduced"] is True
    # one builder, same series, same grids: the session JSON and analyze agree exactly
    for block, keys in (
        ("rheology", ("frequency_Hz", "storage_modulus_Pa", "loss_modulus_Pa", "tan_delta")),
        ("relaxation", ("time_s", "modulus_Pa")),
    ):
        for key in keys:
            np.testing.assert_allclose(out[block][key], result[block][key], rtol=1e-12)
        assert out[block]["stderr_basis"] == "fit_covariance"
    for key in ("E_inf_Pa", "E_Pa", "rho_s"):
        np.testing.assert_allclose(
            out["relaxation"]["prony"][key], result["relaxation"]["prony"][key], rtol=1e-12
        )
    d = tmp_path / "csv"
    assert sorted(p.name for p in d.iterdir()) == [
        "creep.csv",
        "relaxation.csv",
        "rheology.csv",
        "spectrum.csv",
    ]
    rh = np.genfromtxt(d / "rheology.csv", delimiter=",", names=True)
    np.testing.assert_allclose(rh["frequency_Hz"], result["rheology"]["frequency_Hz"], 1e-15)
    np.testing.assert_allclose(rh["tan_delta"], result["rheology"]["tan_delta"], 1e-12)
    se = rh["storage_modulus_stderr_Pa"]
    assert (
        np.all(np.isfinite(se)) and np.all(se > 0) and np.all(se < 0.05 * rh["storage_modulus_Pa"])
    )
    rel = np.genfromtxt(d / "relaxation.csv", delimiter=",", names=True)
    np.testing.assert_allclose(
        rel["relaxation_modulus_Pa"], result["relaxation"]["modulus_Pa"], 1e-12
    )


def test_demo_report_shows_rheology(demo_run) -> None:
    _work, result, _bag, report = demo_run
    page = report.read_text()
    assert "<h2>Rheology</h2>" in page and "rheology.png" in page
    assert (report.parent / "rheology.png").stat().st_size > 10_000
    assert "Relaxation modulus E(t)" in page
    results = json.loads((report.parent / "results.json").read_text())
    np.testing.assert_allclose(
        results["rheology"]["storage_modulus_Pa"],
        result["rheology"]["storage_modulus_Pa"],
        rtol=1e-12,
    )
