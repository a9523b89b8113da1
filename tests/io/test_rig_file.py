"""Rig description files: refusals (one line each) and the per-node overrides, without ROS."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from nbvs_ros.core.physics.plant import PlantConfig
from nbvs_ros.io.rig_file import RigFileError, load_rig_file, parse_rig

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "config" / "rigs" / "example_rig.yaml"


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "rig.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def _refused(tmp_path: Path, text: str) -> str:
    with pytest.raises(RigFileError) as info:
        load_rig_file(_write(tmp_path, text))
    msg = str(info.value)
    assert "\n" not in msg and str(tmp_path / "rig.yaml") in msg, msg
    return msg


def test_unknown_key_is_refused_with_its_path_and_the_known_keys(tmp_path) -> None:
    msg = _refused(
        tmp_path,
        "z_dynamics:\n  modes:\n    - {frequency_Hz: 2000, damping_ratio: 0.5, weigth: 1}\n",
    )
    assert "z_dynamics.modes[0].weigth" in msg
    assert "frequency_Hz, damping_ratio, weight" in msg
    top = _refused(tmp_path, "cantilver: {spring_constant_N_per_m: 0.1}\n")
    assert "cantilver" in top and "cantilever" in top and "hysteresis" in top


def test_missing_file_and_bad_yaml_are_one_line(tmp_path) -> None:
    with pytest.raises(RigFileError, match="does not exist"):
        load_rig_file(tmp_path / "nope.yaml")
    msg = _refused(tmp_path, "hysteresis: {thresholds_V: [0, 1\n")
    assert "not valid YAML at line" in msg
    assert "top level must be a mapping" in _refused(tmp_path, "- 1\n- 2\n")


@pytest.mark.parametrize(
    ("text", "key", "why"),
    [
        ("noise: {photodiode_V_rms: .nan}\n", "noise.photodiode_V_rms", "not finite"),
        ("noise: {photodiode_V_rms: nan}\n", "noise.photodiode_V_rms", "not finite"),
        ("cantilever: {spring_constant_N_per_m: -0.1}\n", "spring_constant_N_per_m", "range"),
        ("cantilever: {spring_constant_N_per_m: yes}\n", "spring_constant_N_per_m", "boolean"),
        ("cantilever: {sensitivity_m_per_V: abc}\n", "sensitivity_m_per_V", "expected a number"),
        ("z_dynamics: {dc_gain_m_per_V: 0}\n", "dc_gain_m_per_V", "out of range"),
        ("z_dynamics: {modes: 3}\n", "z_dynamics.modes", "non-empty list"),
        ("hysteresis: {thresholds_V: [0, 1], weights: 1}\n", "hysteresis.weights", "list"),
        ("hysteresis: {thresholds_V: [0, -1], weights: [1, 1]}\n", "thresholds_V[1]", "range"),
        ("hysteresis: {thresholds_V: [0, 1]}\n", "hysteresis", "missing weights"),
        ("indenter: {kind: sphere}\n", "indenter.kind", "one of paraboloid, cone, flat"),
        ("sample: {prony: {J0_per_Pa: 1e-6, J_per_Pa: [1e-7]}}\n", "sample.prony", "tau_s"),
        ("drive: {v_min_V: 5, v_max_V: 1}\n", "drive", "must be <"),
        ("drive: {hold_max_V: 60, v_max_V: 50}\n", "drive", "hold_max_V"),
    ],
)
def test_bad_values_are_refused_naming_the_key(tmp_path, text, key, why) -> None:
    msg = _refused(tmp_path, text)
    assert key in msg and why in msg, msg


@pytest.mark.parametrize(
    "text",
    [
        "hysteresis: {thresholds_V: [0, 1, 2], weights: [0.5, 0.5]}\n",
        "sample: {prony: {J0_per_Pa: 1e-6, J_per_Pa: [-1e-7, -1e-7], tau_s: [1e-3]}}\n",
    ],
)
def test_list_lengths_must_agree(tmp_path, text) -> None:
    msg = _refused(tmp_path, text)
    assert "got 2" in msg or "one tau per J_i" in msg or "one weight per threshold" in msg, msg


def test_hysteresis_thresholds_must_increase(tmp_path) -> None:
    msg = _refused(tmp_path, "hysteresis: {thresholds_V: [0, 2, 1], weights: [1, 1, 1]}\n")
    assert "hysteresis" in msg and "strictly increasing" in msg


def test_example_rig_has_none_of_the_papers_values() -> None:
    rig = load_rig_file(EXAMPLE)
    paper, mine = PlantConfig(), rig.plant
    assert mine.z_dynamics.dc_gain_m_per_V != paper.z_dynamics.dc_gain_m_per_V
    assert not {m.frequency_Hz for m in mine.z_dynamics.modes} & {
        m.frequency_Hz for m in paper.z_dynamics.modes
    }
    assert mine.hysteresis != paper.hysteresis
    for a in ("spring_constant_N_per_m", "sensitivity_m_per_V"):
        assert getattr(mine.calibration, a) != getattr(paper.calibration, a)
    assert mine.prony.J0_per_Pa != paper.prony.J0_per_Pa
    assert not set(mine.prony.tau_s) & set(paper.prony.tau_s)
    assert not set(mine.prony.J_per_Pa) & set(paper.prony.J_per_Pa)
    assert mine.tip != paper.tip and mine.noise_V_rms != paper.noise_V_rms
    assert math.isfinite(mine.hard_reference_stiffness_N_per_m)


def test_overrides_name_real_node_parameters_and_follow_the_calibration_section(
    tmp_path,
) -> None:
    pytest.importorskip("rclpy")
    from nbvs_ros.nodes import (
        compliance_estimator,
        deflection_sensor,
        miic_learner,
        sim_plant,
        z_piezo_driver,
    )

    tables = {
        "sim_plant": sim_plant.PARAMS,
        "deflection_sensor": deflection_sensor.PARAMS,
        "compliance_estimator": compliance_estimator.PARAMS,
        "miic_learner": miic_learner.PARAMS,
        "z_piezo_driver": z_piezo_driver.PARAMS,
    }
    doc = yaml.safe_load(EXAMPLE.read_text())
    doc["drive"].update(v_min_V=-5.0, v_max_V=60.0, max_slew_V_per_s=1e6)
    rig = parse_rig(doc, "example")
    for node, values in rig.overrides.items():
        table = {p.name: p for p in tables[node]}
        for name, value in values.items():
            assert name in table, (node, name)
            assert type(value) is type(table[name].default), (node, name)  # ROS types
            assert table[name].check(value) is None, (node, name, value)
    # The whole sim_plant table fed through its own builder gives the loader's plant.
    p = {q.name: q.default for q in sim_plant.PARAMS} | rig.overrides["sim_plant"]
    assert sim_plant.plant_config(p) == rig.plant
    # The lab knows its lever and tip ...
    assert rig.overrides["deflection_sensor"] == {
        "spring_constant_n_per_m": 0.2,
        "sensitivity_m_per_v": 60e-9,
    }
    assert rig.overrides["compliance_estimator"] == {
        "indenter": "paraboloid",
        "tip_radius_m": 500e-9,
        "poisson_ratio": 0.45,
    }
    # ... unless it believes otherwise.
    doc["calibration"] = {"spring_constant_N_per_m": 0.21, "tip_radius_m": 4.8e-7}
    wrong = parse_rig(doc, "example")
    assert wrong.overrides["deflection_sensor"]["spring_constant_n_per_m"] == 0.21
    assert wrong.overrides["deflection_sensor"]["sensitivity_m_per_v"] == 60e-9
    assert wrong.overrides["compliance_estimator"]["tip_radius_m"] == 4.8e-7
    assert wrong.overrides["sim_plant"]["spring_constant_n_per_m"] == 0.2  # the truth


def test_numbers_yaml_reads_as_text_and_empty_file(tmp_path) -> None:
    rig = load_rig_file(_write(tmp_path, "z_dynamics: {dc_gain_m_per_V: 2e-8}\n"))
    assert rig.overrides == {"sim_plant": {"z_dc_gain_m_per_v": 2e-8}}
    assert load_rig_file(_write(tmp_path, "# nothing\n")).overrides == {}
    rigid = load_rig_file(_write(tmp_path, "hard_reference: {stiffness_N_per_m: 0}\n"))
    assert rigid.plant.hard_reference_stiffness_N_per_m == math.inf


MISCALIBRATED = REPO / "config" / "rigs" / "miscalibrated_rig.yaml"


def test_miscalibrated_rig_gives_the_true_lever_to_the_plant_and_the_belief_to_the_sensor():
    pytest.importorskip("rclpy")
    from nbvs_ros.nodes import deflection_sensor, sim_plant

    rig = load_rig_file(MISCALIBRATED)
    assert rig.overrides["sim_plant"] == {
        "spring_constant_n_per_m": 0.08,
        "sensitivity_m_per_v": 70e-9,
        "cantilever_resonance_hz": 30e3,
        "cantilever_quality_factor": 20.0,
        "temperature_k": 298.15,
        "surface_position_m": 1e-6,
        # the sample written out (the paper's Table II average)
        "prony_j0_per_pa": 9.11e-6,
        "prony_j_per_pa": [-2.37e-6, -1.51e-6, -1.53e-6, -2.08e-6],
        "prony_tau_s": [5.08e-5, 4.65e-4, 2.90e-3, 2.53e-2],
    }
    assert rig.overrides["deflection_sensor"] == {
        "spring_constant_n_per_m": 0.065,
        "sensitivity_m_per_v": 85e-9,
    }
    assert rig.plant.surface_position_m == 1e-6  # the tip 1 um above the surface at 0 V
    assert rig.plant.calibration.spring_constant_N_per_m == 0.08
    for node, table in (("sim_plant", sim_plant.PARAMS), ("deflection_sensor",
                                                          deflection_sensor.PARAMS)):  # fmt: skip
        params = {p.name: p for p in table}
        for name, value in rig.overrides[node].items():
            assert params[name].check(value) is None, (node, name, value)
    p = {q.name: q.default for q in sim_plant.PARAMS} | rig.overrides["sim_plant"]
    assert sim_plant.plant_config(p) == rig.plant


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("approach: {start_gap_m: -1e-9}\n", "approach.start_gap_m"),
        ("approach: {start_gap_m: 2e-3}\n", "approach.start_gap_m"),
        ("approach: {hamaker_constant_J: -1e-20}\n", "approach.hamaker_constant_J"),
        ("environment: {temperature_K: 0}\n", "environment.temperature_K"),
        ("cantilever: {quality_factor: .nan}\n", "cantilever.quality_factor"),
        ("cantilever: {temperature_K: 300}\n", "cantilever.temperature_K"),
    ],
)
def test_approach_and_thermal_fields_are_checked(tmp_path, text, key) -> None:
    msg = _refused(tmp_path, text)
    assert f": {key}:" in msg, msg
