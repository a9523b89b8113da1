"""``nbvs demo --rig-file config/rigs/example_rig.yaml``: a rig with none of the paper's values,
measured end to end (in this process, ``cli.main``); MIIC tracks it and the fit recovers the
configured material."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from tests.helpers.session_fixtures import run_cli

pytestmark = [pytest.mark.ros, pytest.mark.slow]

REPO = Path(__file__).resolve().parent.parent
EXAMPLE = REPO / "config" / "rigs" / "example_rig.yaml"


def test_demo_on_the_example_rig_tracks_and_recovers_its_material(tmp_path) -> None:
    out = run_cli(["demo", "--rig-file", str(EXAMPLE), "--json", "s.json", "--no-report"], tmp_path)
    assert out.code == 0, out.output()
    result = out.json("s.json")
    truth = yaml.safe_load(EXAMPLE.read_text())  # the file itself, not the loader
    # The rig that ran is on record: in the JSON and as the nodes' override params files.
    assert result["rig_description"]["file"] == str(EXAMPLE)
    assert result["rig_description"]["cantilever"] == truth["cantilever"]
    assert result["rig"]["backend"] == "sim" and result["rig"]["transport"] == "dds"
    record = tmp_path / f"{result['session_id']}-params" / "sim_plant.override.yaml"
    plant = yaml.safe_load(record.read_text())["sim_plant"]["ros__parameters"]
    assert plant["z_dc_gain_m_per_v"] == truth["z_dynamics"]["dc_gain_m_per_V"]
    log = (tmp_path / "nbvs-demo-nodes.log").read_text()
    assert "z 14 nm/V with 3 modes, K_t 0.2 N/m, hard reference 1000 N/m" in log
    # MIIC: AC-part E2 of the best iteration <= 2 % within 6 iterations.
    its = result["miic"]["iterations"]
    assert 1 <= len(its) <= 6
    best = next(i for i in its if i["run_id"] == result["miic"]["best_run_id"])
    assert best["e2_ac_percent"] <= 2.0, its
    # Prony: every parameter within 3 % of the configured material.
    want = truth["sample"]["prony"]
    got = result["prony"]
    assert result["order"] == len(want["tau_s"])
    assert got["J0"] == pytest.approx(want["J0_per_Pa"], rel=0.03)
    assert got["J"] == pytest.approx(want["J_per_Pa"], rel=0.03)
    assert got["tau"] == pytest.approx(want["tau_s"], rel=0.03)
    # The 500 nm sphere at 3 nN stays in the Hertz range (h/R < 0.1): no such warning.
    assert "hertz_large_indentation" not in [w["code"] for w in result["warnings"]]

    def errs(a: list, b: list) -> str:
        return ", ".join(f"{100 * (x / y - 1):+.2f}" for x, y in zip(a, b, strict=True))

    print(
        f"best AC E2 {best['e2_ac_percent']:.3f} % at iteration {best['iteration']}; Prony "
        f"errors (%): J0 {100 * (got['J0'] / want['J0_per_Pa'] - 1):+.2f}, "
        f"J {errs(got['J'], want['J_per_Pa'])}, tau {errs(got['tau'], want['tau_s'])}"
    )
