"""The report's cantilever-calibration section (synthetic closed-form calibration bags)."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from nbvs_ros.bag.session import load_calibration, load_session
from nbvs_ros.commands import report as report_cmd
from nbvs_ros.core.calibration.sensitivity import contact_line
from nbvs_ros.core.physics.cantilever import BOLTZMANN_J_PER_K, optical_lever_factor
from nbvs_ros.report import build_report
from nbvs_ros.report.data import calibration_psd, force_curve_line
from tests.helpers import calibration_bag as cb
from tests.helpers.session_bag import write_session_bag


@pytest.fixture(scope="module")
def cal_report(tmp_path_factory):
    d = tmp_path_factory.mktemp("calrep")
    bag = cb.write_calibration_bag(d / "bag")
    args = argparse.Namespace(bags=[bag], out=d / "report")
    assert report_cmd.run(args) == 0
    return d / "report"


def test_contact_line_recovers_the_free_level_of_a_rigid_ramp() -> None:
    # V = V_free + (z - z_c) / C_t exactly on the contact points
    a, v_free = contact_line(cb.Z, cb.V, cb.FITTED, 1 / cb.C_T, cb.Z_C, cb.SEM)
    assert v_free == pytest.approx(cb.V_FREE, abs=1e-12)
    assert a == pytest.approx(cb.V_FREE - cb.Z_C / cb.C_T, rel=1e-12)
    # unequal weights do not move an exact line
    sem = np.linspace(1e-4, 5e-4, cb.Z.size)
    assert contact_line(cb.Z, cb.V, cb.FITTED, 1 / cb.C_T, cb.Z_C, sem)[1] == pytest.approx(
        cb.V_FREE, abs=1e-12
    )


def test_calibration_only_report_has_the_section_and_pngs(cal_report) -> None:
    html = (cal_report / "report.html").read_text(encoding="utf-8")
    assert "Cantilever calibration" in html
    for png in ("calibration_force_curve.png", "calibration_thermal_psd.png"):
        assert (cal_report / png).stat().st_size > 10_000
        assert f'src="{png}"' in html
    assert f'data-value="{cb.K_T!r}" data-stderr="{cb.K_T_STDERR!r}"' in html
    assert f'data-value="{cb.C_T!r}" data-stderr="{cb.C_T_STDERR!r}"' in html
    assert "applied to the deflection sensor</th><td>no" in html
    assert "the sensor held K<sub>t</sub> = 65 mN/m, C<sub>t</sub> = 85 nm/V before" in html
    assert "Table I" not in html  # no MIIC runs
    res = json.loads((cal_report / "results.json").read_text())
    c = res["cantilever_calibration"]
    assert res["kind"] == "calibration"
    assert c["spring_constant_N_per_m"] == cb.K_T
    assert c["sensitivity_m_per_V_stderr"] == cb.C_T_STDERR
    assert c["f0_Hz"] == cb.F0_HZ and c["Q"] == cb.Q and c["temperature_K"] == cb.T_K
    assert c["thermal_psd_model"] == "recorded"
    assert [f["file"] for f in res["figures"]] == [
        "calibration_force_curve.png",
        "calibration_thermal_psd.png",
    ]


def test_force_curve_line_is_the_written_one(tmp_path) -> None:
    rec = load_calibration(cb.write_calibration_bag(tmp_path / "b")).record
    assert rec.force_curve is not None
    _, v_free = force_curve_line(rec.force_curve)  # type: ignore[misc]
    assert v_free == pytest.approx(cb.V_FREE, abs=1e-12)


def test_psd_refit_when_the_result_lacks_parameters(tmp_path) -> None:
    """Broken details_json: the PSD figure refits; the refit finds the simulated lever."""
    rec = load_calibration(cb.write_calibration_bag(tmp_path / "b", details_json="{")).record
    cp = calibration_psd(rec)
    assert cp is not None and cp.source == "refit" and cp.params is not None
    a, f0, q, _ = cp.params
    assert f0 == pytest.approx(cb.F0_HZ, rel=0.01)
    assert q == pytest.approx(cb.Q, rel=0.15)
    truth = optical_lever_factor(1) * BOLTZMANN_J_PER_K * cb.T_K / (cb.K_T * cb.C_T**2)
    assert math.pi * a * f0 * q / 2 == pytest.approx(truth, rel=0.1)
    # the recorded path draws exactly the recorded parameters
    rec2 = load_calibration(cb.write_calibration_bag(tmp_path / "c")).record
    cp2 = calibration_psd(rec2)
    assert cp2 is not None and cp2.source == "recorded"
    assert cp2.params == (cb.true_amplitude_V2_per_Hz(), cb.F0_HZ, cb.Q, 0.0)
    assert cp2.band_Hz == (10e3, 90e3)


def test_report_of_a_session_with_calibration(tmp_path) -> None:
    sid = "s20261215T000010-x"

    def extra(w, put):
        cb.write_calibration_topics(w, put, sid)

    write_session_bag(tmp_path / "bag", sid, extra=extra)
    loaded = load_session(tmp_path / "bag")
    page = build_report(loaded.session, tmp_path / "out")
    html = page.read_text(encoding="utf-8")
    assert 'id="cantilever-calibration"' in html
    # the calibration figures sit in their section, the session's figures after it
    assert html.index("calibration_thermal_psd.png") < html.index("<h2>Figures</h2>")
    assert html.index('src="tracking.png"') > html.index("<h2>Figures</h2>")
    res = json.loads((tmp_path / "out" / "results.json").read_text())
    assert res["cantilever_calibration"]["spring_constant_N_per_m"] == cb.K_T
    assert res["calibration"]["spring_constant_N_per_m"] == 0.065  # the runs' calibration


def test_report_without_calibration_has_no_section(tmp_path) -> None:
    write_session_bag(tmp_path / "bag", "s20261215T000011-x")
    page = build_report(load_session(tmp_path / "bag").session, tmp_path / "out")
    assert "Cantilever calibration" not in page.read_text(encoding="utf-8")
    assert "cantilever_calibration" not in json.loads(
        (tmp_path / "out" / "results.json").read_text()
    )


def test_report_of_a_hostile_calibration_bag_builds(tmp_path, capsys) -> None:
    bag = cb.write_calibration_bag(
        tmp_path / "bag", result={"spring_constant_n_per_m": math.nan}, details_json="{"
    )
    assert report_cmd.run(argparse.Namespace(bags=[bag], out=tmp_path / "out")) == 0
    err = capsys.readouterr().err
    assert "warning: the recorded cantilever calibration result is ignored" in err
    html = (tmp_path / "out" / "report.html").read_text(encoding="utf-8")
    assert "no usable calibration result" in html
    assert (tmp_path / "out" / "calibration_thermal_psd.png").exists()
    res = json.loads((tmp_path / "out" / "results.json").read_text())
    assert res["cantilever_calibration"]["has_result"] is False
    assert res["cantilever_calibration"]["thermal_psd_model"] == "refit"
