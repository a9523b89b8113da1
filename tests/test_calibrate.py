"""Done-when of issue 14: calibration, approach and withdraw on a miscalibrated simulated rig.

Truths: the rig description file itself (config/rigs/miscalibrated_rig.yaml: the rig's true
K_t = 0.08 N/m and C_t = 70 nm/V, while its ``calibration`` block - what the lab believes,
given to the deflection sensor - says 0.065 N/m and 85 nm/V; the sample's Prony series).
The bag is read back with ``rosbags`` (an independent reader) for the calibration topics.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from nbvs_ros.launch import default_config_dir
from tests.commands.cli_procs import cli_env

pytestmark = [pytest.mark.ros, pytest.mark.slow]

RIG = default_config_dir() / "rigs" / "miscalibrated_rig.yaml"


def _truth() -> dict:
    return yaml.safe_load(RIG.read_text())


def _nbvs(tmp_path: Path, *args: str, timeout: float = 400.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "nbvs_ros.cli", *args],
        cwd=tmp_path,
        env=cli_env(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _moduli(prony: dict) -> tuple[float, float]:
    """(instantaneous, relaxed) modulus (Pa) of a Prony series: 1/J(0), 1/J(inf) = 1/J0."""
    j0, js = prony["J0_per_Pa"], prony["J_per_Pa"]
    return 1.0 / (j0 + sum(js)), 1.0 / j0


def test_nbvs_calibrate_finds_the_rigs_true_spring_constant_and_sensitivity(tmp_path):
    out = _nbvs(tmp_path, "calibrate", "--rig-file", str(RIG), "--json", "cal.json")
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    truth = _truth()
    K_true = truth["cantilever"]["spring_constant_N_per_m"]
    C_true = truth["cantilever"]["sensitivity_m_per_V"]
    assert (K_true, C_true) == (0.08, 70e-9)
    assert truth["calibration"]["spring_constant_N_per_m"] == 0.065
    cal = json.loads((tmp_path / "cal.json").read_text())["calibration"]
    K, sK = cal["spring_constant_N_per_m"], cal["spring_constant_N_per_m_stderr"]
    C, sC = cal["sensitivity_m_per_V"], cal["sensitivity_m_per_V_stderr"]
    assert abs(K - K_true) < 0.05 * K_true, cal
    assert abs(C - C_true) < 0.02 * C_true, cal
    assert abs(K - K_true) < 3 * sK and abs(C - C_true) < 3 * sC, cal
    assert 0 < sK < 0.05 * K and 0 < sC < 0.02 * C
    # "30.0e3" is a string to YAML 1.1 (no exponent sign); the rig loader reads it as a float
    assert cal["f0_Hz"] == pytest.approx(float(truth["cantilever"]["resonance_Hz"]), rel=0.02)
    assert cal["method"] == "force_curve+thermal_sho"
    assert "spring constant K_t" in out.stdout and "sensitivity C_t" in out.stdout
    # the calibration-only bag is complete: its thermal run lives on its own topic
    assert json.loads((tmp_path / "cal.json").read_text())["bag_incomplete"] == []

    # the bag holds the raw records and the result on their own topics (rosbags reads them)
    from rosbags.highlevel import AnyReader

    bag = json.loads((tmp_path / "cal.json").read_text())["bag"]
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
    kT = 1.380649e-23 * truth["environment"]["temperature_K"]
    thermal = 0.8174 * kT / (K_true * C_true**2)
    assert thermal < x.var() < 1.5 * thermal


def test_demo_calibrate_recovers_the_moduli_on_the_miscalibrated_rig(tmp_path):
    out = _nbvs(
        tmp_path,
        "demo",
        "--calibrate",
        "--rig-file",
        str(RIG),
        "--json",
        "s.json",
        "--no-report",
    )
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    res = json.loads((tmp_path / "s.json").read_text())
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
    assert "withdrawn" in out.stdout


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
    out = _nbvs(tmp_path, "demo", "--rig-file", str(rig), "--json", "s.json", "--no-report")
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    res = json.loads((tmp_path / "s.json").read_text())
    e0_true, einf_true = _moduli(doc["sample"]["prony"])
    K, C = doc["calibration"]["spring_constant_N_per_m"], doc["calibration"]["sensitivity_m_per_V"]
    Kt, Ct = doc["cantilever"]["spring_constant_N_per_m"], doc["cantilever"]["sensitivity_m_per_V"]
    ratio = (K / Kt) / (C / Ct) ** 0.5
    assert ratio == pytest.approx(0.737, abs=1e-3)
    assert res["instantaneous_modulus_Pa"] / e0_true == pytest.approx(ratio, rel=0.02)
    assert res["relaxed_modulus_Pa"] / einf_true == pytest.approx(ratio, rel=0.02)
