"""``nbvs measure --calibrate`` and ``nbvs calibrate --running`` against ``nbvs launch``: the
calibration applied to the running sensor, and a tip lifted when the graph is stopped after
a node died.

Truths: the rig file (true lever 0.08 N/m, 70 nm/V; the sample's Prony series) and the
stage's own account of its z (its log and the session JSON's approach record).
"""

from __future__ import annotations

import json
import os
import re
import signal
from pathlib import Path

import pytest
import yaml

from nbvs_ros.launch import default_config_dir
from tests.commands.cli_procs import Cli, cli_env, node_pid

pytestmark = [pytest.mark.ros, pytest.mark.slow]

RIG = default_config_dir() / "rigs" / "miscalibrated_rig.yaml"
FIRST_ITERATION = r"iteration 1:"


def _launch(tmp_path: Path, domain_id: int) -> tuple[Cli, dict]:
    env = cli_env(ROS_DOMAIN_ID=str(domain_id))
    launch = Cli(
        ["launch", "--sim", "--rig-file", str(RIG), "--domain-id", str(domain_id)],
        tmp_path,
        env,
        "launch",
    )
    for node in ("probe_controller", "miic_learner", "compliance_estimator", "xy_stage"):
        node_pid(domain_id, node, 60)
    return launch, env


def test_calibrate_running_applies_and_measure_uses_it(tmp_path: Path, domain_id: int) -> None:
    launch, env = _launch(tmp_path, domain_id)
    try:
        cal = Cli(["calibrate", "--running", "--apply", "--json", "cal.json"], tmp_path, env, "cal")
        assert cal.wait(300) == 0, cal.output()
        block = json.loads((tmp_path / "cal.json").read_text())["calibration"]
        assert block["applied"] is True
        assert block["spring_constant_N_per_m"] == pytest.approx(0.08, rel=0.05)
        assert block["sensitivity_m_per_V"] == pytest.approx(70e-9, rel=0.02)
        assert "applied to the deflection sensor: yes" in cal.stdout()
        # a second session on the same graph measures with the applied calibration
        m = Cli(
            ["measure", "--calibrate", "--json", "s.json", "--no-report", "--session-id", "mc"],
            tmp_path,
            env,
            "measure",
        )
        assert m.wait(400) == 0, m.output()
        res = json.loads((tmp_path / "s.json").read_text())
        p = yaml.safe_load(RIG.read_text())["sample"]["prony"]
        e0 = 1.0 / (p["J0_per_Pa"] + sum(p["J_per_Pa"]))
        assert res["instantaneous_modulus_Pa"] == pytest.approx(e0, rel=0.02)
        assert res["calibration"]["applied"] is True
    finally:
        launch.close()


def test_a_graph_stopped_after_a_death_parks_the_stage(tmp_path: Path, domain_id: int) -> None:
    """nbvs launch stops every node when one dies: the stage lifts the tip as it stops."""
    launch, env = _launch(tmp_path, domain_id)
    try:
        m = Cli(
            ["measure", "--calibrate", "--json", "s.json", "--no-report", "--session-id", "k"],
            tmp_path,
            env,
            "measure",
        )
        m.wait_for(FIRST_ITERATION, 240)
        os.kill(node_pid(domain_id, "miic_learner"), signal.SIGKILL)
        assert m.wait(90) == 1, m.output()
        res = json.loads((tmp_path / "s.json").read_text())
        assert res["ok"] is False and "miic_learner" in res["error"]
        launch.wait(60)
        log = launch.stdout() + launch.stderr()
        # the tip was in contact at z ~ 1 um (the start gap): lifted to park_z_m = 0 m, or
        # withdrawn by the session before the graph went down
        lifted = re.findall(r"withdrawn: (?:stage )?z from (\S+) to (\S+) m", log + m.stdout())
        assert lifted, log[-3000:]
        z_from, z_to = (float(v) for v in lifted[-1])
        assert z_from > 0.9e-6 and z_to <= z_from - 0.9e-6, lifted
    finally:
        launch.close()
