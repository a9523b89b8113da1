"""Done-when of issue 14: calibration, approach and withdraw on a miscalibrated simulated rig.

Truths: the rig description file itself (config/rigs/miscalibrated_rig.yaml: the rig's true
K_t = 0.08 N/m and C_t = 70 nm/V, while its ``calibration`` block - what the lab believes,
given to the deflection sensor - says 0.065 N/m and 85 nm/V; the sample's Prony series).
The bag is read back with ``rosbags`` (an independent reader) for the calibration topics.

``nbvs calibrate --running`` and ``nbvs measure --calibrate`` ran on one launched graph of
that rig (tests/helpers/session_fixtures.py ``miscal_launch``, shared with
tests/commands/test_calibrate_cli.py); the other sessions run in this process
(``cli.main``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.helpers.session_fixtures import MISCALIBRATED_RIG as RIG
from tests.helpers.session_fixtures import run_cli

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _truth() -> dict:
    return yaml.safe_load(RIG.read_text())


def _moduli(prony: dict) -> tuple[float, float]:
    """(instantaneous, relaxed) modulus (Pa) of a Prony series: 1/J(0), 1/J(inf) = 1/J0."""
    j0, js = prony["J0_per_Pa"], prony["J_per_Pa"]
    return 1.0 / (j0 + sum(js)), 1.0 / j0


def test_nbvs_calibrate_finds_the_rigs_true_spring_constant_and_sensitivity(miscal_launch):
    out = miscal_launch["calibrate"]  # nbvs calibrate --running --apply on the launched rig
    assert out.code == 0, out.output()
    truth = _truth()
    K_true = truth["cantilever"]["spring_constant_N_per_m"]
    C_true = truth["cantilever"]["sensitivity_m_per_V"]
    assert (K_true, C_true) == (0.08, 70e-9)
    assert truth["calibration"]["spring_constant_N_per_m"] == 0.065
    cal = out.json("cal.json")["calibration"]
    K, sK = cal["spring_constant_N_per_m"], cal["spring_constant_N_per_m_stderr"]
    C, sC = cal["sensitivity_m_per_V"], cal["sensitivity_m_per_V_stderr"]
    assert abs(K - K_true) < 0.05 * K_true, cal
    assert abs(C - C_true) < 0.02 * C_true, cal
    assert abs(K - K_true) < 3 * sK and abs(C - C_true) < 3 * sC, cal
    assert 0 < sK < 0.05 * K and 0 < sC < 0.02 * C
    assert cal["f0_Hz"] == pytest.approx(float(truth["cantilever"]["resonance_Hz"]), rel=0.02)
    assert cal["method"] == "force_curve+thermal_sho"
    assert "spring constant K_t" in out.out and "sensitivity C_t" in out.out

    # the bag holds the raw records and the result on their own topics (rosbags reads them)
    from rosbags.highlevel import AnyReader

    bag = out.json("cal.json")["bag"]
    with AnyReader([Path(bag)]) as reader:
        topics = {c.topic: c for c in reader.connections}
        for t in (
            "/nbvs/calibration/force_curve",
            "/nbvs/calibration/thermal",
            "/nbvs/calibration/result",
        ):
            assert t in topics, sorted(topics)
        curves = [
            reader.deserialize(raw, c.msgtype)
            for c, _t, raw in reader.messages([topics["/nbvs/calibration/force_curve"]])
        ]
        blocks = [
            reader.deserialize(raw, c.msgtype)
            for c, _t, raw in reader.messages([topics["/nbvs/calibration/thermal"]])
        ]
    assert len(curves) == 1 and len(curves[0].z_m) >= 10
    # the ramp's contact part: slope 1/C_true in V per m of stage travel (rigid reference)
    z, v = np.asarray(curves[0].z_m), np.asarray(curves[0].photodiode_v)
    used = np.asarray(curves[0].fitted, dtype=bool)
    slope = np.polyfit(z[used], v[used], 1)[0]
    assert slope == pytest.approx(1 / C_true, rel=0.02)
    n = sum(len(b.data) for b in blocks)
    assert n == blocks[0].record_length and blocks[0].sample_rate_hz >= 100e3
    # the free lever's variance vs equipartition: <V^2> ~ 0.817 kT / (K C^2) + white floor
    x = np.concatenate([np.asarray(b.data) for b in sorted(blocks, key=lambda b: b.block_index)])
    kT = 1.380649e-23 * float(truth["environment"]["temperature_K"])
    thermal = 0.8174 * kT / (K_true * C_true**2)
    assert thermal < x.var() < 1.5 * thermal


def test_measure_calibrate_recovers_the_moduli_on_the_miscalibrated_rig(miscal_launch):
    """``nbvs measure --calibrate`` on the launched rig, its sensor still holding the lab's
    believed lever (the session calibrates, applies, approaches, measures, withdraws)."""
    out = miscal_launch["measure"]
    assert out.code == 0, out.output()
    res = out.json("s.json")
    truth = _truth()["sample"]["prony"]
    e0_true, einf_true = _moduli(truth)
    e0 = res["instantaneous_modulus_Pa"]
    einf = res["relaxed_modulus_Pa"]
    assert e0 == pytest.approx(e0_true, rel=0.02), (e0, e0_true)
    assert einf == pytest.approx(einf_true, rel=0.02), (einf, einf_true)
    cal = res["calibration"]
    assert cal["applied"] is True
    assert cal["spring_constant_N_per_m"] == pytest.approx(0.08, rel=0.05)
    # the approach onto the sample reached the preload with at most 20 % overshoot
    assert 0 <= res["approach"]["overshoot_fraction"] <= 0.2, res["approach"]
    # the budget now carries the calibration's uncertainty
    assert res["calibration_relative_stderr"] is not None and res["calibration_relative_stderr"] > 0
    # the runs used the calibration: the bag's last rig parameters hold it
    from nbvs_ros.bag.session import load_session

    ls = load_session(Path(res["bag"]))
    sensor = ls.session.rig_parameters["deflection_sensor"]
    assert sensor["spring_constant_n_per_m"] == cal["spring_constant_N_per_m"]
    assert sensor["sensitivity_m_per_v"] == cal["sensitivity_m_per_V"]
    assert "withdrawn" in out.out


def test_without_calibrate_the_moduli_are_off_by_the_calibration_error(tmp_path):
    """The same rig with the tip already in contact, measured with the believed lever.

    Closed form: F = K C V (Eq. 6) and h = C (V_H - V_S) (Eq. 7), so h^(3/2) / F scales as
    C^(1/2) / K and every modulus as K / C^(1/2): with K and C believed 0.065 N/m and
    85 nm/V for a true 0.08 N/m and 70 nm/V, E_believed / E_true = 0.8125 / 1.1019 = 0.737.
    """
    doc = _truth()
    doc["approach"] = {"start_gap_m": 0.0}  # in contact at 0 V, as the paper's rig
    rig = tmp_path / "in_contact.yaml"
    rig.write_text(yaml.safe_dump(doc))
    out = run_cli(["demo", "--rig-file", str(rig), "--json", "s.json", "--no-report"], tmp_path)
    assert out.code == 0, out.output()
    res = out.json("s.json")
    e0_true, einf_true = _moduli(doc["sample"]["prony"])
    K, C = doc["calibration"]["spring_constant_N_per_m"], doc["calibration"]["sensitivity_m_per_V"]
    Kt, Ct = doc["cantilever"]["spring_constant_N_per_m"], doc["cantilever"]["sensitivity_m_per_V"]
    ratio = (K / Kt) / (C / Ct) ** 0.5
    assert ratio == pytest.approx(0.737, abs=1e-3)
    assert res["instantaneous_modulus_Pa"] / e0_true == pytest.approx(ratio, rel=0.02)
    assert res["relaxed_modulus_Pa"] / einf_true == pytest.approx(ratio, rel=0.02)


def test_nbvs_calibrate_on_the_nidaqmx_sim_board(tmp_path):
    """The same calibration through daq_rig and the daq stage, the real nidaqmx library over
    gRPC against ``nbvs sim-daq --rig-file``: approach and force curve move the stage z on
    Dev1/ao2, the thermal tune records Dev1/ai0 alone on the board's own clock."""
    argv = ["calibrate", "--rig", "nidaqmx-sim", "--rig-file", str(RIG), "--json", "cal.json"]
    out = run_cli(argv, tmp_path)
    assert out.code == 0, out.output()
    truth = _truth()
    K_true = truth["cantilever"]["spring_constant_N_per_m"]
    C_true = truth["cantilever"]["sensitivity_m_per_V"]
    res = out.json("cal.json")
    assert res["rig"]["backend"] == "nidaqmx" and res["rig"]["transport"] == "grpc"
    assert res["rig"]["acquire"] is True
    cal = res["calibration"]
    assert abs(cal["spring_constant_N_per_m"] - K_true) < 0.05 * K_true, cal
    assert abs(cal["sensitivity_m_per_V"] - C_true) < 0.02 * C_true, cal
    assert cal["f0_Hz"] == pytest.approx(float(truth["cantilever"]["resonance_Hz"]), rel=0.02)
    # the approach closed the rig file's start gap with the stage z
    assert cal["approach"]["contact_z_m"] == pytest.approx(
        float(truth["approach"]["start_gap_m"]), rel=0.02
    )
    # the thermal record's white floor is the runs' photodiode noise density:
    # one-sided 2 sigma^2 / f_plant (0.5 mV rms per sample at 50 kHz, the default rig)
    floor = cal["thermal_fit"]["floor_V2_per_Hz"]
    assert floor == pytest.approx(2 * 0.5e-3**2 / 50e3, rel=0.05)
    assert not res["bag_incomplete"], res["bag_incomplete"]
