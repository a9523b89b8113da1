"""The cantilever calibration recorded in a bag: loading, hostile contents, ``bag info``."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from nbvs_ros.bag.session import (
    CalibrationOnlyBagError,
    load_calibration,
    load_session,
)
from nbvs_ros.commands.bag import main as bag_main
from tests.helpers import calibration_bag as cb
from tests.helpers.session_bag import write_session_bag


@pytest.fixture(scope="module")
def cal_bag(tmp_path_factory):
    return cb.write_calibration_bag(tmp_path_factory.mktemp("cal") / "bag")


def test_load_calibration_returns_the_numbers_written(cal_bag) -> None:
    c = load_calibration(cal_bag)
    assert c.warnings == []
    assert c.calibrate_only
    assert c.session_id == "s20261215T000000-cal"
    r = c.record.result
    assert r is not None
    assert r["spring_constant_N_per_m"] == cb.K_T
    assert r["spring_constant_N_per_m_stderr"] == cb.K_T_STDERR
    assert r["sensitivity_m_per_V"] == cb.C_T
    assert r["sensitivity_m_per_V_stderr"] == cb.C_T_STDERR
    assert (r["f0_Hz"], r["Q"], r["temperature_K"]) == (cb.F0_HZ, cb.Q, cb.T_K)
    # the C_t came from the recorded force curve (C_t = 1/slope): both methods named
    assert r["method"] == "force_curve+thermal_sho"
    assert r["sensitivity_points"] == int(cb.FITTED.sum())
    assert r["nominal"] == {"spring_constant_N_per_m": cb.K_NOMINAL, "sensitivity_m_per_V": 85e-9}
    assert r["applied"] is False  # the sensor still holds the nominal values
    assert r["sensitivity_r_squared"] is None  # 0 in the message = not given
    fc = c.record.force_curve
    assert fc is not None
    np.testing.assert_array_equal(fc.z_m, cb.Z)
    np.testing.assert_array_equal(fc.photodiode_V, cb.V)
    np.testing.assert_array_equal(fc.fitted, cb.FITTED)
    assert fc.contact_z_m == cb.Z_C and fc.slope_V_per_m == 1 / cb.C_T
    th = c.record.thermal
    assert th is not None and th.sample_rate_Hz == cb.THERMAL_RATE_HZ
    np.testing.assert_array_equal(th.photodiode_V, cb.thermal_record())
    assert c.rig_parameters == {"deflection_sensor": {"gain": 1.0}}


def test_load_session_refuses_a_calibration_only_bag_in_one_line(cal_bag) -> None:
    with pytest.raises(CalibrationOnlyBagError) as exc:
        load_session(cal_bag)
    text = str(exc.value)
    assert "\n" not in text and "calibration-only" in text and "nbvs bag info" in text


def test_session_bag_without_calibration_loads_as_before(tmp_path) -> None:
    write_session_bag(tmp_path / "b", "s20261215T000001-x")
    loaded = load_session(tmp_path / "b")
    assert loaded.session.calibration_record is None
    assert loaded.warnings == []


def test_session_bag_with_calibration_carries_it(tmp_path) -> None:
    sid = "s20261215T000002-x"

    def extra(w, put):
        cb.write_calibration_topics(w, put, sid)

    write_session_bag(tmp_path / "b", sid, extra=extra)
    loaded = load_session(tmp_path / "b")
    rec = loaded.session.calibration_record
    assert rec is not None and rec.result is not None
    assert rec.result["spring_constant_N_per_m"] == cb.K_T
    # the session's rig parameters hold K = 0.065 N/m, C = 85 nm/V: not the result
    assert rec.result["applied"] is False
    assert loaded.warnings == []


@pytest.mark.parametrize(
    ("kw", "check", "needle"),
    [
        (
            {"result": {"spring_constant_n_per_m": math.nan}},
            lambda rec: rec.result is None and rec.force_curve is not None,
            "spring_constant_n_per_m",
        ),
        (
            {"result": {"sensitivity_m_per_v": -70e-9}},
            lambda rec: rec.result is None,
            "sensitivity_m_per_v",
        ),
        (
            {"result": {"f0_hz": -3.0, "q_stderr": math.inf}},
            lambda rec: (
                rec.result["f0_Hz"] is None
                and rec.result["Q_stderr"] is None
                and rec.result["spring_constant_N_per_m"] == cb.K_T
            ),
            "f0_hz",
        ),
        (
            {"details_json": "{not json"},
            lambda rec: rec.result["thermal_fit"] == {} and rec.details == {},
            "details_json",
        ),
        ({"details_json": "[1, 2]"}, lambda rec: rec.details == {}, "details_json"),
        ({"drop_block": 2}, lambda rec: rec.thermal is None, "thermal record"),
        (
            {"curve": {"photodiode_v": [1.0, 2.0]}},
            lambda rec: rec.force_curve is None and rec.result["method"] == "thermal_sho",
            "force curve",
        ),
        (
            {"curve": {"fitted": [True, False]}},
            lambda rec: not rec.force_curve.fitted.any(),
            "fitted",
        ),
    ],
)
def test_malformed_calibration_loads_with_a_warning(tmp_path, kw, check, needle) -> None:
    bag = cb.write_calibration_bag(tmp_path / "bag", **kw)
    c = load_calibration(bag)
    assert check(c.record)
    assert any(needle in w for w in c.warnings), c.warnings
    assert all("\n" not in w for w in c.warnings)


def test_session_bag_with_a_hostile_calibration_still_loads(tmp_path) -> None:
    sid = "s20261215T000003-x"

    def extra(w, put):
        cb.write_calibration_topics(
            w, put, sid, result={"spring_constant_n_per_m": -1.0}, details_json="{"
        )

    write_session_bag(tmp_path / "b", sid, extra=extra)
    loaded = load_session(tmp_path / "b")
    rec = loaded.session.calibration_record
    assert rec is not None and rec.result is None and rec.thermal is not None
    assert any("calibration result is ignored" in w for w in loaded.warnings)


def test_bag_info_prints_the_calibration_line(cal_bag, capsys) -> None:
    assert bag_main(["info", str(cal_bag), "--no-runs"]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("calibration:"))
    m = re.match(
        r"calibration: K_t (\S+) \+- (\S+) N/m, C_t (\S+) \+- (\S+) nm/V, "
        r"f0 (\S+) \+- (\S+) kHz, Q (\S+) \+- (\S+)",
        line,
    )
    assert m, line
    vals = [float(g) for g in m.groups()]
    expected = [cb.K_T, cb.K_T_STDERR, 70.0, 0.0012, 30.0, 0.009, cb.Q, 0.25]
    assert vals == pytest.approx(expected, rel=1e-4)


def test_bag_info_names_an_unusable_result(tmp_path, capsys) -> None:
    bag = cb.write_calibration_bag(tmp_path / "bag", result={"spring_constant_n_per_m": math.nan})
    assert bag_main(["info", str(bag), "--no-runs"]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("calibration:"))
    assert "UNUSABLE" in line and "spring_constant_n_per_m = nan" in line


def test_bag_without_calibration_has_no_calibration_line(tmp_path, capsys) -> None:
    write_session_bag(tmp_path / "b", "s20261215T000004-x")
    assert bag_main(["info", str(tmp_path / "b"), "--no-runs"]) == 0
    assert "calibration:" not in capsys.readouterr().out


def test_load_calibration_of_a_bag_without_one_is_a_one_line_error(tmp_path) -> None:
    from nbvs_ros.bag import BagError

    write_session_bag(tmp_path / "b", "s20261215T000005-x")
    with pytest.raises(BagError, match="nbvs calibrate"):
        load_calibration(tmp_path / "b")


def test_applied_comes_from_the_end_event(tmp_path) -> None:
    """A session that applied the result says so in its 'end' event."""
    from nbvs_ros.bag.calibration import calibration_record
    from nbvs_ros.graph import Topics

    bag = cb.write_calibration_bag(tmp_path / "bag")
    c = load_calibration(bag)
    assert c.record.result["applied"] is False
    # same messages, an end event saying applied: True
    from nbvs_ros.bag.reader import BagReader
    from nbvs_ros.bag.session import _assemble

    _, other = _assemble(BagReader(bag, warn=False), bag, [])
    rec = calibration_record(other, [], {"calibration": {"applied": True}}, other[Topics.RIG])
    assert rec is not None and rec.result["applied"] is True
    json.dumps(rec.result)  # JSON-ready
