"""``nbvs measure --calibrate`` and ``nbvs calibrate --running`` against ``nbvs launch``: the
calibration applied to the running sensor, and a tip lifted when the graph is stopped after
a node died.

All on one graph, ``nbvs launch --sim --rig-file config/rigs/miscalibrated_rig.yaml``
(tests/helpers/session_fixtures.py ``miscal_launch``): ``measure --calibrate``, then
``calibrate --running --apply``, then a ``measure --calibrate`` whose learner is killed.

Truths: the rig file (true lever 0.08 N/m, 70 nm/V; the sample's Prony series) and the
stage's own account of its z (its log and the session JSON's approach record); the killed
session's bag read with ``rosbags`` (an independent reader).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import yaml

from tests.helpers.session_fixtures import MISCALIBRATED_RIG as RIG

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _first_rig_parameters(bag: Path):
    """The first /nbvs/rig_parameters message of ``bag``, read with rosbags."""
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/nbvs/rig_parameters"]
        for c, _t, raw in reader.messages(connections=conns):
            return reader.deserialize(raw, c.msgtype)
    raise AssertionError(f"{bag} has no /nbvs/rig_parameters")


def _killed_json(miscal_launch: dict) -> dict:
    path = miscal_launch["work"] / "k.json"
    assert path.is_file(), f"{path} was not written:\n{miscal_launch['killed'].output()}"
    return json.loads(path.read_text())


def test_calibrate_running_applies_and_measure_uses_it(miscal_launch) -> None:
    cal = miscal_launch["calibrate"]
    assert cal.code == 0, cal.output()
    block = cal.json("cal.json")["calibration"]
    assert block["applied"] is True
    assert block["spring_constant_N_per_m"] == pytest.approx(0.08, rel=0.05)
    assert block["sensitivity_m_per_V"] == pytest.approx(70e-9, rel=0.02)
    assert "applied to the deflection sensor: yes" in cal.out
    # a session on the same graph measures with a calibration applied (its own)
    m = miscal_launch["measure"]
    assert m.code == 0, m.output()
    res = m.json("s.json")
    p = yaml.safe_load(RIG.read_text())["sample"]["prony"]
    e0 = 1.0 / (p["J0_per_Pa"] + sum(p["J_per_Pa"]))
    assert res["instantaneous_modulus_Pa"] == pytest.approx(e0, rel=0.02)
    assert res["calibration"]["applied"] is True
    # the next session found --apply's values on the running sensor (its bag's first rig
    # parameters, read before that session calibrated)
    killed = _killed_json(miscal_launch)
    first = _first_rig_parameters(Path(killed["bag"]))
    assert first.spring_constant_n_per_m == block["spring_constant_N_per_m"], first
    assert first.sensitivity_m_per_v == block["sensitivity_m_per_V"], first


def test_a_graph_stopped_after_a_death_parks_the_stage(miscal_launch) -> None:
    """nbvs launch stops every node when one dies: the stage lifts the tip as it stops."""
    m = miscal_launch["killed"]
    assert miscal_launch["killed_rc"] == 1, m.output()
    res = _killed_json(miscal_launch)
    assert res["ok"] is False and "miic_learner" in res["error"]
    log = miscal_launch["launch_log"]
    # the tip was in contact at z ~ 1 um (the start gap): lifted to park_z_m = 0 m, or
    # withdrawn by the session before the graph went down.  Only what was logged after the
    # killed session's first iteration counts: before it, its calibration (and the earlier
    # sessions') withdrew from the hard surface with the same kind of line.
    after = log[log.rindex("iteration 1:") :] + m.stdout()[m.stdout().index("iteration 1:") :]
    lifted = re.findall(r"withdrawn: (?:stage )?z from (\S+) to (\S+) m", after)
    assert lifted, log[-3000:]
    z_from, z_to = (float(v) for v in lifted[-1])
    assert z_from > 0.9e-6 and z_to <= z_from - 0.9e-6, lifted
    # The session did not wait for a withdraw nobody could answer any more (it once waited
    # out its 30 s for it: "withdraw: no answer within 30 s"): the launcher stopped
    # probe_controller with the rest, and the session noticed it leave (or, if the goal
    # found nobody, gave up after its 3 s for the goal's acceptance).
    tail = m.stdout()[m.stdout().index("iteration 1:") :]
    assert "no answer within 30 s" not in tail, tail
    assert miscal_launch["killed_exit_s"] < 20.0, (miscal_launch["killed_exit_s"], tail)
