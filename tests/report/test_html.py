"""build_report / build_comparison write complete, consistent report folders."""

from __future__ import annotations

import dataclasses
import json
import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from nbvs_ros.report import build_comparison, build_report
from nbvs_ros.report.build import REPORT_HTML, RESULTS_JSON, SPECS
from nbvs_ros.report.html_format import fmt_pm, fmt_sci

from . import example_session


class _Collector(HTMLParser):
    """Collects <img src>, and per table class the numeric cells (data-value, inner HTML)."""

    def __init__(self, raw: str) -> None:
        super().__init__(convert_charrefs=True)
        self.raw = raw
        self.imgs: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag == "img":
            self.imgs.append(dict(attrs)["src"] or "")


def _table(raw: str, cls: str) -> str:
    m = re.search(rf'<table class="{cls}">(.*?)</table>', raw, re.S)
    assert m, f"no table {cls}"
    return m.group(1)


def _rows(table: str) -> list[list[tuple[dict[str, str], str]]]:
    """Rows of (attributes, inner HTML) of the <td> cells."""
    out = []
    for row in re.findall(r"<tr[^>]*>(.*?)</tr>", table, re.S):
        cells = []
        for attrs, inner in re.findall(r"<td([^>]*)>(.*?)</td>", row, re.S):
            cells.append((dict(re.findall(r'([\w-]+)="([^"]*)"', attrs)), inner))
        if cells:
            out.append(cells)
    return out


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    return build_report(example_session(), tmp_path_factory.mktemp("report") / "nested")


def test_build_report_writes_all_files(report: Path) -> None:
    out = report.parent
    assert report.name == REPORT_HTML and report.is_file()
    assert (out / RESULTS_JSON).is_file()
    for spec in SPECS:
        png = out / spec.file
        assert png.is_file(), spec.file
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_results_json_matches_analysis(report: Path) -> None:
    s = example_session()
    a = s.analysis
    r = json.loads((report.parent / RESULTS_JSON).read_text())
    assert r["session_id"] == s.session_id
    assert r["order"] == a.fit.order == len(r["prony"]["tau"])
    ser = a.fit.series
    assert r["prony"]["J0"] == ser.J0_per_Pa
    assert r["prony"]["J"] == list(ser.J_per_Pa)
    assert r["prony"]["tau"] == list(ser.tau_s)
    assert r["prony"]["J0_stderr"] == ser.J0_stderr
    assert r["prony"]["J_stderr"] == list(ser.J_stderr)
    assert r["prony"]["tau_stderr"] == list(ser.tau_stderr)
    assert r["instantaneous_modulus_Pa"] == a.instantaneous_modulus_Pa
    assert r["relaxed_modulus_Pa"] == a.relaxed_modulus_Pa
    assert r["instantaneous_modulus_stderr_Pa"] == a.instantaneous_modulus_stderr_Pa
    assert r["relaxed_modulus_stderr_Pa"] == a.relaxed_modulus_stderr_Pa
    pf = a.paper_fit
    assert r["paper"]["real"]["J"] == list(pf.real.J_per_Pa)
    assert r["paper"]["real"]["J0"] == pf.real.J0_per_Pa
    assert r["paper"]["imag"]["J0"] is None  # NA in Table II
    assert r["paper"]["imag"]["tau"] == list(pf.imag.tau_s)
    assert r["paper"]["average"]["tau_stderr"] == list(pf.average.tau_stderr)
    assert r["joint"]["J"] == list(a.joint_fit.series.J_per_Pa)
    rows = r["table_I"]
    assert [x["iteration"] for x in rows] == [it.iteration for it in s.iterations]
    for x, it in zip(rows, s.iterations, strict=True):
        assert x["e2_percent"] == it.e2_percent and x["einf_percent"] == it.einf_percent
        assert x["e2_ac_percent"] == it.e2_ac_percent
    assert r["calibration"]["sensitivity_m_per_V"] == s.calibration.sensitivity_m_per_V
    assert r["tip"]["radius_m"] == s.tip.radius_m
    assert r["z_axis"]["bandwidth_Hz"] > 0
    assert r["software_versions"]["report"]["matplotlib"]
    assert [f["file"] for f in r["figures"]] == [spec.file for spec in SPECS]


def test_html_images_exist(report: Path) -> None:
    raw = report.read_text(encoding="utf-8")
    c = _Collector(raw)
    c.feed(raw)
    assert len(c.imgs) == len(SPECS)
    for src in c.imgs:
        assert "/" not in src and (report.parent / src).is_file(), src
    assert "http://" not in raw and "https://" not in raw  # opens offline


def params_of(s) -> list[float]:
    return [s.J0_per_Pa, *s.J_per_Pa, *s.tau_s]


def params_stderr_of(s) -> list[float]:
    return [s.J0_stderr, *s.J_stderr, *s.tau_stderr]


def test_html_table_ii_cells(report: Path) -> None:
    a = example_session().analysis
    raw = report.read_text(encoding="utf-8")
    rows = _rows(_table(raw, "table-ii"))
    n = a.joint_fit.order
    assert len(rows) == 1 + 2 * n
    pf = a.paper_fit
    cols = [pf.real, pf.imag, pf.average, a.joint_fit.series]
    rel = a.budget.relative_calibration_stderr  # headline (joint) fit: calibration, total
    for r, row in enumerate(rows):
        assert len(row) == 6
        ser = a.fit.series
        v = params_of(ser)[r]
        se = params_stderr_of(ser)[r]
        cal = rel * abs(v) if r <= n else 0.0  # every J scales, taus do not move
        assert float(row[4][0]["data-value"]) == pytest.approx(cal, rel=1e-12, abs=0)
        assert float(row[5][0]["data-value"]) == pytest.approx(np.hypot(se, cal), rel=1e-12)
        for c, (attrs, inner) in enumerate(row[:4]):
            ser = cols[c]
            if r == 0:
                v, se = ser.J0_per_Pa, ser.J0_stderr
            elif r <= n:
                v, se = ser.J_per_Pa[r - 1], ser.J_stderr[r - 1]
            else:
                v, se = ser.tau_s[r - 1 - n], ser.tau_stderr[r - 1 - n]
            if not np.isfinite(v):
                assert inner == "NA" and "data-value" not in attrs
                continue
            assert float(attrs["data-value"]) == v
            assert float(attrs["data-stderr"]) == se
            assert inner == fmt_pm(v, se, sci=True)


def test_html_table_i_and_moduli(report: Path) -> None:
    s = example_session()
    a = s.analysis
    raw = report.read_text(encoding="utf-8")
    table = _table(raw, "table-i")
    rows = _rows(table)
    assert len(rows) == len(s.iterations)
    # AC part first (the headline, cf. the paper's Table I), whole signal beside, labelled
    heads = re.findall(r"<th[^>]*>(.*?)</th>", table, re.S)
    assert heads[1:5] == [
        "E<sub>2</sub> AC part (%)",
        "E<sub>∞</sub> AC part (%)",
        "E<sub>2</sub> whole signal (%)",
        "E<sub>∞</sub> whole signal (%)",
    ]
    for row, it in zip(rows, s.iterations, strict=True):
        assert row[0][1] == str(it.iteration)
        # the AC-part E2 recomputed by hand from the iteration's force record
        zd = s.desired_force_N
        if it.run is not None:
            e = it.run.force_N - zd
            e2_ac = 100 * np.sqrt(np.sum(e**2) / np.sum((zd - zd.mean()) ** 2))
            assert it.e2_ac_percent == pytest.approx(e2_ac, rel=1e-9)
        values = [it.e2_ac_percent, it.einf_ac_percent, it.e2_percent, it.einf_percent]
        for (attrs, inner), v in zip(row[1:5], values, strict=True):
            assert float(attrs["data-value"]) == v
            assert inner == fmt_sci(v)
    mod = _rows(_table(raw, "moduli"))
    assert float(mod[0][0][0]["data-value"]) == a.instantaneous_modulus_Pa
    assert float(mod[0][0][0]["data-stderr"]) == a.instantaneous_modulus_stderr_Pa
    assert float(mod[1][0][0]["data-value"]) == a.relaxed_modulus_Pa
    assert mod[0][0][1] == fmt_pm(a.instantaneous_modulus_Pa, a.instantaneous_modulus_stderr_Pa)
    rel = a.budget.relative_calibration_stderr
    for row, (E, se) in zip(
        mod,
        [
            (a.instantaneous_modulus_Pa, a.instantaneous_modulus_stderr_Pa),
            (a.relaxed_modulus_Pa, a.relaxed_modulus_stderr_Pa),
        ],
        strict=True,
    ):
        assert float(row[3][0]["data-value"]) == pytest.approx(rel * E, rel=1e-12, abs=0)
        assert float(row[4][0]["data-value"]) == pytest.approx(np.hypot(se, rel * E), rel=1e-12)


def test_html_escapes_text(tmp_path: Path) -> None:
    s = dataclasses.replace(
        example_session(),
        session_id="<script>x</script>",
        bag_path="/bags/a&b <1>",
        rig_parameters={"piezo": {"<gain>": 1.5}},
        software_versions={"ros": "jazzy <x>"},
    )
    page = build_report(s, tmp_path)
    raw = page.read_text(encoding="utf-8")
    assert "<script>" not in raw
    assert "&lt;script&gt;x&lt;/script&gt;" in raw
    assert "/bags/a&amp;b &lt;1&gt;" in raw
    assert "piezo.&lt;gain&gt;" in raw and "jazzy &lt;x&gt;" in raw
    r = json.loads((tmp_path / RESULTS_JSON).read_text())
    assert r["rig_parameters"] == {"piezo": {"<gain>": 1.5}}


def test_build_report_without_analysis(tmp_path: Path) -> None:
    s = dataclasses.replace(example_session(), analysis=None)
    page = build_report(s, tmp_path)
    assert page.is_file()
    r = json.loads((tmp_path / RESULTS_JSON).read_text())
    assert r["has_analysis"] is False and "prony" not in r
    files = {f["file"] for f in r["figures"]}
    assert files == {spec.file for spec in SPECS if not spec.needs_analysis}
    assert all((tmp_path / f).is_file() for f in files)


def test_build_comparison(tmp_path: Path) -> None:
    s = example_session()
    other = dataclasses.replace(s, session_id="second", bag_path="/bags/second")
    bare = dataclasses.replace(s, session_id="no-analysis", analysis=None)
    page = build_comparison([s, other, bare], tmp_path / "cmp")
    out = page.parent
    raw = page.read_text(encoding="utf-8")
    c = _Collector(raw)
    c.feed(raw)
    assert len(c.imgs) == 2 and all((out / src).is_file() for src in c.imgs)
    r = json.loads((out / RESULTS_JSON).read_text())
    assert [x["session_id"] for x in r["sessions"]] == ["test-1s", "second", "no-analysis"]
    assert r["sessions"][1]["relaxed_modulus_Pa"] == s.analysis.relaxed_modulus_Pa
    rows = _rows(_table(raw, "compare"))
    assert len(rows) == 3
    assert float(rows[0][3][0]["data-value"]) == s.analysis.fit.series.J0_per_Pa
    assert float(rows[0][4][0]["data-value"]) == s.analysis.instantaneous_modulus_Pa
    with pytest.raises(ValueError):
        build_comparison([], tmp_path / "none")


def test_html_rheology_and_results_json(report: Path) -> None:
    a = example_session().analysis
    raw = report.read_text(encoding="utf-8")
    assert "<h2>Rheology</h2>" in raw and "rheology.png" in raw
    sec = raw.split("<h2>Rheology</h2>", 1)[1].split("<h2>", 1)[0]
    rows = _rows(sec.split("</table>", 1)[0])
    dm = a.dynamic_moduli(a.rheology_frequencies_Hz(6))
    assert len(rows) == 6
    for row, Ep in zip(rows, dm.storage_Pa, strict=True):
        assert float(row[1][0]["data-value"]) == pytest.approx(float(Ep), rel=1e-12)
    r = json.loads((report.parent / RESULTS_JSON).read_text())
    assert r["rheology"]["storage_modulus_Pa"] == pytest.approx(
        a.rheology_dict()["storage_modulus_Pa"]
    )
    assert r["relaxation"]["prony"]["E_inf_Pa"] == pytest.approx(1 / a.series.J0_per_Pa)
