"""The indenter as node parameters: names, defaults from the core dataclass, and the core
objects the nodes build from them (no graph: the parameter tables and builders only)."""

from __future__ import annotations

import pytest

from nbvs_ros.core.identification.analysis import AnalysisInputError
from nbvs_ros.core.model.indenter import INDENTERS, Indenter
from nbvs_ros.nodes import bag_analysis, compliance_estimator, sim_plant
from nbvs_ros.nodes.params import core_kwargs

NAMES = ("indenter", "tip_radius_m", "half_angle_deg", "punch_radius_m", "poisson_ratio")


@pytest.mark.parametrize("module", [compliance_estimator, sim_plant])
def test_indenter_parameters_default_to_the_core_dataclass(module):
    table = {p.name: p for p in module.PARAMS}
    assert set(NAMES) <= set(table)
    d = Indenter()
    assert table["indenter"].choices == INDENTERS and table["indenter"].default == d.kind
    assert table["tip_radius_m"].default == d.radius_m
    assert table["half_angle_deg"].default == d.half_angle_deg
    assert table["punch_radius_m"].default == d.punch_radius_m
    assert table["poisson_ratio"].default == d.poisson_ratio
    assert table["indenter"].check("pyramid") and not table["indenter"].check("cone")
    assert table["half_angle_deg"].check(90.0) and not table["half_angle_deg"].check(70.0)
    values = {p.name: p.default for p in module.PARAMS}
    values.update(indenter="cone", half_angle_deg=35.0, poisson_ratio=0.4)
    assert Indenter(**core_kwargs(Indenter, module.PARAMS, values)) == Indenter.cone(35.0, 0.4)


def test_sim_plant_simulates_the_configured_indenter():
    values = {p.name: p.default for p in sim_plant.PARAMS}
    assert sim_plant.plant_config(values).tip == Indenter()
    values.update(indenter="flat", punch_radius_m=2e-7)
    assert sim_plant.plant_config(values).tip == Indenter.flat(2e-7)
    # the rig is built once at start-up: the indenter parameters are read-only there
    ro = {p.name: p.read_only for p in sim_plant.PARAMS}
    assert all(ro[n] for n in NAMES)


def test_estimator_indenter_changes_apply_to_the_next_estimate():
    ro = {p.name: p.read_only for p in compliance_estimator.PARAMS}
    assert not any(ro[n] for n in NAMES)


def test_bag_analysis_can_override_the_recorded_indenter():
    table = {p.name: p for p in bag_analysis.PARAMS}
    assert table["indenter"].choices == ("", *INDENTERS) and table["indenter"].default == ""
    assert table["half_angle_deg"].default == 0.0 and table["punch_radius_m"].default == 0.0

    values = {p.name: p.default for p in bag_analysis.PARAMS}
    recorded = Indenter.cone(35.0, 0.45)
    assert bag_analysis.override_indenter(values, recorded) == recorded
    values.update(half_angle_deg=50.0)
    assert bag_analysis.override_indenter(values, recorded) == Indenter.cone(50.0, 0.45)
    values.update(indenter="flat", half_angle_deg=0.0, punch_radius_m=3e-7, poisson_ratio=0.5)
    assert bag_analysis.override_indenter(values, recorded) == Indenter.flat(3e-7, 0.5)
    values.update(tip_radius_m=1e-7)
    with pytest.raises(AnalysisInputError, match="radius_m applies to the paraboloid only"):
        bag_analysis.override_indenter(values, recorded)
