"""``nbvs analyze --json`` rheology blocks and ``--export-csv`` against the true Table II series."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from nbvs_ros.core.rheology import relaxation_series
from nbvs_ros.core.rig import TABLE_II_AVERAGE, Sampling
from nbvs_ros.core.synthetic import synthetic_record
from tests.helpers.records import write_record_csv

ROOT = Path(__file__).resolve().parents[2]
NBVS = Path(sys.executable).with_name("nbvs")


def _nbvs(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [str(NBVS)] if NBVS.exists() else [sys.executable, "-m", "nbvs_ros.cli"]
    return subprocess.run(
        [*cmd, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300
    )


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


def test_json_moduli_match_true_series(exported: tuple[Path, dict]) -> None:
    _, out = exported
    rh = out["rheology"]
    f = np.asarray(rh["frequency_Hz"])
    assert f.size > 10 and np.all(np.diff(np.log(f)) > 0)
    band = out["spectrum"]["band_Hz"]
    assert f[0] >= band[0] * 0.99 and f[-1] <= band[1] * 1.01
    w = 2 * np.pi * f
    Jstar = TABLE_II_AVERAGE.J0_per_Pa + sum(
        Ji * 1j * w * ti / (1 + 1j * w * ti)
        for Ji, ti in zip(TABLE_II_AVERAGE.J_per_Pa, TABLE_II_AVERAGE.tau_s, strict=True)
    )
    E = 1 / Jstar
    np.testing.assert_allclose(rh["storage_modulus_Pa"], E.real, rtol=0.01)
    np.testing.assert_allclose(rh["loss_modulus_Pa"], E.imag, rtol=0.01)
    np.testing.assert_allclose(rh["tan_delta"], E.imag / E.real, rtol=0.01)
    for key in ("storage_modulus_stderr_Pa", "loss_modulus_stderr_Pa", "tan_delta_stderr"):
        assert len(rh[key]) == f.size and all(v >= 0 for v in rh[key])
    rel = out["relaxation"]
    true = relaxation_series(TABLE_II_AVERAGE)
    assert rel["prony"]["E_inf_Pa"] == pytest.approx(true.E_inf_Pa, rel=0.01)
    assert len(rel["prony"]["rho_s"]) == len(rel["prony"]["E_Pa"]) == out["order"]
    np.testing.assert_allclose(
        rel["modulus_Pa"], true.modulus(np.asarray(rel["time_s"])), rtol=0.01
    )


def test_csv_files(exported: tuple[Path, dict]) -> None:
    d, out = exported
    heads = {
        "spectrum.csv": ["frequency_Hz", "storage_compliance_per_Pa", "loss_compliance_per_Pa"],
        "rheology.csv": ["frequency_Hz", "storage_modulus_Pa", "loss_modulus_Pa", "tan_delta"],
        "creep.csv": ["time_s", "creep_compliance_per_Pa", "creep_compliance_stderr_per_Pa"],
        "relaxation.csv": ["time_s", "relaxation_modulus_Pa", "relaxation_modulus_stderr_Pa"],
    }
    for name, cols in heads.items():
        with (d / "D" / name).open(newline="") as fh:
            rows = list(csv.reader(fh))
        assert rows[0][: len(cols)] == cols
        data = np.loadtxt(d / "D" / name, delimiter=",", skiprows=1)
        assert data.shape == (len(rows) - 1, len(rows[0]))
        assert np.all(np.isfinite(data))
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
