"""``nbvs analyze --json`` rheology blocks and ``--export-csv`` (CSV records and session bags)
against the closed forms of the true Table II series (tests/helpers/rheology_truth.py: the
complex-compliance inversion and a fixed-Talbot inversion of Ebar(s) = 1/(s J*(s)), written
independently of core/model/rheology.py)."""

from __future__ import annotations

import csv
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from nbvs_ros.core.model.rig import TABLE_II_AVERAGE, Sampling
from nbvs_ros.core.physics.synthetic import synthetic_record
from tests.helpers import rheology_truth as truth
from tests.helpers.records import write_record_csv
from tests.helpers.session_fixtures import run_nbvs


def _nbvs(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """``nbvs ARGS`` in this process (``cli.main``) in ``cwd``."""
    return run_nbvs(list(args), cwd)


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    d = tmp_path_factory.mktemp("rheo")
    p, h = synthetic_record(duration_s=1.0)
    write_record_csv(
        d / "x.csv", Sampling().sample_rate_Hz, fmt="%.18e", force_N=p, indentation_m=h
    )
    r = _nbvs("analyze", "x.csv", "--export-csv", "D", "--json", "r.json", "--no-report", cwd=d)
    assert r.returncode == 0, r.stderr
    return d, json.loads((d / "r.json").read_text())


def check_against_true_series(out: dict, rtol: float = 0.01) -> dict[str, float]:
    """The JSON's rheology/relaxation blocks vs the true Table II closed forms; max rel. errors."""
    S = TABLE_II_AVERAGE
    rh, rel = out["rheology"], out["relaxation"]
    f = np.asarray(rh["frequency_Hz"])
    E = truth.complex_modulus(S.J0_per_Pa, S.J_per_Pa, S.tau_s, f)
    t = np.asarray(rel["time_s"])
    Et = truth.relaxation_modulus(S.J0_per_Pa, S.J_per_Pa, S.tau_s, t)
    err = {
        "storage": truth.max_rel_error(rh["storage_modulus_Pa"], E.real),
        "loss": truth.max_rel_error(rh["loss_modulus_Pa"], E.imag),
        "tan_delta": truth.max_rel_error(rh["tan_delta"], E.imag / E.real),
        "relaxation": truth.max_rel_error(rel["modulus_Pa"], Et),
    }
    print("max relative error vs the true series:", err)
    assert all(v < rtol for v in err.values()), err
    assert rel["prony"]["E_inf_Pa"] == pytest.approx(1 / S.J0_per_Pa, rel=rtol)
    assert t[0] == 0 and rel["modulus_Pa"][0] == pytest.approx(
        1 / S.J_instantaneous_per_Pa, rel=rtol
    )
    return err


def test_json_moduli_match_true_series(exported: tuple[Path, dict]) -> None:
    _, out = exported
    rh = out["rheology"]
    f = np.asarray(rh["frequency_Hz"])
    assert f.size > 10 and np.all(np.diff(np.log(f)) > 0)
    band = out["spectrum"]["band_Hz"]
    assert f[0] >= band[0] * 0.99 and f[-1] <= band[1] * 1.01
    check_against_true_series(out)
    for key in ("storage_modulus_stderr_Pa", "loss_modulus_stderr_Pa", "tan_delta_stderr"):
        assert len(rh[key]) == f.size and all(v >= 0 for v in rh[key])
    rel = out["relaxation"]
    assert len(rel["modulus_stderr_Pa"]) == len(rel["time_s"])
    assert rh["stderr_basis"] == rel["stderr_basis"] == "fit_covariance"
    assert len(rel["prony"]["rho_s"]) == len(rel["prony"]["E_Pa"]) == out["order"]


def read_both(path: Path) -> tuple[list[list[str]], np.ndarray]:
    """(rows by the csv module, structured array by numpy.genfromtxt(names=True))."""
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    return rows, np.genfromtxt(path, delimiter=",", names=True)


def test_csv_files(exported: tuple[Path, dict]) -> None:
    d, out = exported
    heads = {
        "spectrum.csv": ["frequency_Hz", "storage_compliance_per_Pa", "loss_compliance_per_Pa"],
        "rheology.csv": ["frequency_Hz", "storage_modulus_Pa", "loss_modulus_Pa", "tan_delta"],
        "creep.csv": ["time_s", "creep_compliance_per_Pa", "creep_compliance_stderr_per_Pa"],
        "relaxation.csv": ["time_s", "relaxation_modulus_Pa", "relaxation_modulus_stderr_Pa"],
    }
    for name, cols in heads.items():
        rows, arr = read_both(d / "D" / name)
        assert rows[0][: len(cols)] == cols
        assert list(arr.dtype.names) == rows[0] and arr.size == len(rows) - 1
        data = np.array(rows[1:], dtype=float)
        assert data.shape == (len(rows) - 1, len(rows[0]))
        assert np.all(np.isfinite(data))
        for j, col in enumerate(rows[0]):
            np.testing.assert_array_equal(arr[col], data[:, j])
    assert sorted(p.name for p in (d / "D").iterdir()) == sorted(heads)  # no temporaries left
    rh = np.loadtxt(d / "D" / "rheology.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(rh[:, 1], out["rheology"]["storage_modulus_Pa"], rtol=1e-12)
    sp = np.loadtxt(d / "D" / "spectrum.csv", delimiter=",", skiprows=1)
    assert sp.shape[0] == out["spectrum"]["n_points"] and np.all(sp[:, 2] > 0)


def test_unwritable_dir_one_line(exported: tuple[Path, dict]) -> None:
    d, _ = exported
    (d / "afile").write_text("x")
    r = _nbvs("analyze", "x.csv", "--export-csv", "afile/sub", "--no-report", cwd=d)
    assert r.returncode == 2
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: cannot write CSV files to afile/sub")


def test_existing_files_refused_unless_force(exported: tuple[Path, dict]) -> None:
    d, _ = exported
    (d / "E").mkdir()
    (d / "E" / "rheology.csv").write_text("old sample\n")
    (d / "E" / "notes.txt").write_text("mine\n")
    r = _nbvs("analyze", "x.csv", "--export-csv", "E", "--no-report", cwd=d)
    assert r.returncode == 2 and r.stdout == ""  # refused before the analysis
    err = r.stderr.strip().splitlines()
    assert err == [
        "error: --export-csv E already holds rheology.csv: pass --force to overwrite them, "
        "or another folder"
    ]
    assert (d / "E" / "rheology.csv").read_text() == "old sample\n"
    r = _nbvs("analyze", "x.csv", "--export-csv", "E", "--force", "--no-report", cwd=d)
    assert r.returncode == 0, r.stderr
    rows, _ = read_both(d / "E" / "rheology.csv")
    assert rows[0][:2] == ["frequency_Hz", "storage_modulus_Pa"] and len(rows) > 10
    assert (d / "E" / "notes.txt").read_text() == "mine\n"  # other files are left alone


def test_dir_that_is_a_file_one_line(exported: tuple[Path, dict]) -> None:
    d, _ = exported
    (d / "plain").write_text("x")
    r = _nbvs("analyze", "x.csv", "--export-csv", "plain", "--no-report", cwd=d)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "error: --export-csv plain is a file, not a folder: pass a folder path (it is created)"
    ]


def test_bag_export_matches_true_series(tmp_path: Path) -> None:
    """``nbvs analyze BAG --export-csv``: a session bag (synthetic Table II runs, written with
    the project's BagWriter) gives the same blocks and files as a record does."""
    from tests.helpers.session_bag import write_session_bag

    write_session_bag(tmp_path / "bag", "syn-rheo")
    r = _nbvs(
        "analyze", "bag", "--order", "4", "--export-csv", "out", "--json", "a.json",
        "--no-report", cwd=tmp_path,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    out = json.loads((tmp_path / "a.json").read_text())
    assert out["session_id"] == "syn-rheo"
    check_against_true_series(out)
    rows, arr = read_both(tmp_path / "out" / "rheology.csv")
    assert rows[0][:4] == ["frequency_Hz", "storage_modulus_Pa", "loss_modulus_Pa", "tan_delta"]
    np.testing.assert_allclose(arr["loss_modulus_Pa"], out["rheology"]["loss_modulus_Pa"], 1e-15)
    rows, arr = read_both(tmp_path / "out" / "relaxation.csv")
    assert rows[0] == ["time_s", "relaxation_modulus_Pa", "relaxation_modulus_stderr_Pa"]
    np.testing.assert_allclose(arr["relaxation_modulus_Pa"], out["relaxation"]["modulus_Pa"], 1e-15)
    assert np.all(np.isfinite(arr["relaxation_modulus_stderr_Pa"]))
