"""The indenter of a session bag: read from the recorded estimator parameters by reanalysis.

Bags written with the project's BagWriter (tests/helpers/session_bag.py): exact Lee-Radok runs
of a cone (truth: Table II), the estimator's parameters as the recorder stores them in
``/nbvs/rig_parameters.parameters_json``; old bags without an ``indenter`` are the paraboloid.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from nbvs_ros.bag import BagError
from nbvs_ros.bag.session import load_session, reanalyze
from nbvs_ros.commands import analyze
from nbvs_ros.core.identification.analysis import FitOptions, analyze_records
from nbvs_ros.core.model.indenter import Indenter
from nbvs_ros.core.model.rig import TABLE_II_AVERAGE, Tip
from tests.helpers.session_bag import write_session_bag

T2 = TABLE_II_AVERAGE
CONE = Indenter.cone(70.0)


def estimator_params(**override) -> str:
    """parameters_json as the recorder writes it: every node's parameters by node name."""
    est = {
        "indenter": "paraboloid",
        "tip_radius_m": 57e-9,
        "half_angle_deg": 70.0,
        "punch_radius_m": 100e-9,
        "poisson_ratio": 0.5,
        "cutoff_hz": 4500.0,
        "bins_per_decade": 20.0,
        "max_order": 6,
        "static_indentation": "given",
    }
    return json.dumps({"compliance_estimator": {**est, **override}})


@pytest.fixture(scope="module")
def cone_bag(tmp_path_factory):
    bag = tmp_path_factory.mktemp("bags") / "cone-1"
    params = estimator_params(indenter="cone", half_angle_deg=70.0)
    write_session_bag(bag, "cone-1", params, tip=CONE, duration_s=2.0)
    return bag


def test_reanalysis_uses_the_recorded_cone(cone_bag):
    loaded = load_session(cone_bag)
    assert loaded.session.tip == CONE
    res = reanalyze(loaded, order=None)
    assert res.indenter == CONE
    assert res.instantaneous_modulus_Pa == pytest.approx(T2.instantaneous_modulus_Pa, rel=0.01)
    assert res.relaxed_modulus_Pa == pytest.approx(T2.relaxed_modulus_Pa, rel=0.01)
    # the same as the live estimator's call on the same runs (same code, same samples)
    s = loaded.session
    h = s.hard_run.deflection_m - s.soft_run.deflection_m
    live = analyze_records(
        s.soft_run.force_N, h, s.sample_rate_Hz, CONE, fit=FitOptions(order=None)
    )
    np.testing.assert_array_equal(res.spectrum.value, live.spectrum.value)
    assert res.series.tau_s == live.series.tau_s


def test_the_cli_reads_and_overrides_the_recorded_indenter(cone_bag, tmp_path, capsys):
    out = tmp_path / "r.json"
    assert analyze.main([str(cone_bag), "--order", "0", "--json", str(out), "--no-report"]) == 0
    d = json.loads(out.read_text())
    assert d["indenter"]["kind"] == "cone" and d["indenter"]["half_angle_deg"] == 70.0
    assert d["relaxed_modulus_Pa"] == pytest.approx(T2.relaxed_modulus_Pa, rel=0.01)
    # a different half-angle (the recorded kind stays): C scales as 1/tan(alpha); one run
    # (the order as live) for the JSON and the report
    rep = tmp_path / "rep"
    argv = [str(cone_bag), "--half-angle-deg", "60", "--json", str(out), "--report", str(rep)]
    assert analyze.main(argv) == 0
    d60 = json.loads(out.read_text())
    assert d60["indenter"]["kind"] == "cone" and d60["indenter"]["half_angle_deg"] == 60.0
    # the report shows the indenter analysed, not only the recorded one
    results = json.loads((rep / "results.json").read_text())
    assert results["tip"]["kind"] == "cone" and results["tip"]["half_angle_deg"] == 60.0
    # the recorded kind refuses another kind's parameter
    assert analyze.main([str(cone_bag), "--tip-radius", "1e-7", "--no-report"]) == 2
    assert "--tip-radius applies to the paraboloid only" in capsys.readouterr().err


def test_old_bag_without_indenter_is_the_paraboloid(tmp_path):
    bag = tmp_path / "old-1"
    write_session_bag(bag, "old-1", json.dumps({"compliance_estimator": {"cutoff_hz": 4500.0}}))
    loaded = load_session(bag)
    assert loaded.session.tip == Indenter() == Tip().indenter
    res = reanalyze(loaded)
    s = loaded.session
    h = s.hard_run.deflection_m - s.soft_run.deflection_m
    before = analyze_records(
        s.soft_run.force_N, h, s.sample_rate_Hz, Tip(), fit=FitOptions(order=2)
    )
    np.testing.assert_array_equal(res.spectrum.value, before.spectrum.value)
    assert res.series.J0_per_Pa == before.series.J0_per_Pa


@pytest.mark.parametrize(
    ("override", "pattern"),
    [
        (dict(indenter="pyramid"), "one of paraboloid, cone, flat"),
        (dict(indenter="cone", half_angle_deg=91.0), r"\(0, 90\) deg"),
        (dict(indenter="flat", punch_radius_m="wide"), "punch radius must be > 0 m"),
    ],
)
def test_unusable_recorded_indenter_is_a_one_line_bag_error(tmp_path, override, pattern):
    bag = tmp_path / "bad-1"
    write_session_bag(bag, "bad-1", estimator_params(**override))
    with pytest.raises(BagError, match=pattern) as exc:
        load_session(bag)
    assert "\n" not in str(exc.value) and "--indenter" in str(exc.value)
