"""Report tables with a known calibration budget: statistical, calibration, total columns."""

from __future__ import annotations

import dataclasses
import math
import re

import pytest

from nbvs_ros.core.identification.budget import propagate_calibration
from nbvs_ros.core.identification.uncertainty import CalibrationUncertainty, paraboloid_sources
from nbvs_ros.core.model.rig import Calibration
from nbvs_ros.report.tables import moduli_table, table_ii

from . import example_session


def _values(html: str) -> list[list[float | None]]:
    rows = []
    for tr in re.findall(r"<tbody>(.*?)</tbody>", html, re.S)[0].split("</tr>")[:-1]:
        cells = [re.search(r'data-value="([^"]+)"', td) for td in re.findall(r"<td[^>]*>", tr)]
        rows.append([float(c.group(1)) if c else None for c in cells])
    return rows


def test_budget_columns_against_closed_form():
    s = example_session()
    a = s.analysis
    unc = CalibrationUncertainty(0.0065, 4.25e-9, 5.7e-9, None)  # K 10 %, C_t 5 %, R 10 %
    src = paraboloid_sources(s.tip, unc, Calibration())
    b = propagate_calibration(
        a.fit.series,
        a.fit.covariance,
        src,
        instantaneous_modulus_stderr_Pa=a.instantaneous_modulus_stderr_Pa,
        relaxed_modulus_stderr_Pa=a.relaxed_modulus_stderr_Pa,
    )
    a2 = dataclasses.replace(a, budget=b)
    rel = math.sqrt(0.1**2 + (0.5 * 0.05) ** 2 + (0.5 * 0.1) ** 2)
    mod = moduli_table(a2)
    assert "Not included (standard error unknown): poisson_ratio" in mod
    rows = _values(mod)
    for row, E, se in (
        (rows[0], a.instantaneous_modulus_Pa, a.instantaneous_modulus_stderr_Pa),
        (rows[1], a.relaxed_modulus_Pa, a.relaxed_modulus_stderr_Pa),
    ):
        assert row[0] == E
        assert row[3] == pytest.approx(rel * E, rel=1e-9)
        assert row[4] == pytest.approx(math.hypot(se, rel * E), rel=1e-9)
    t2 = _values(table_ii(a2))
    ser = a.fit.series
    n = ser.order
    for k, row in enumerate(t2):
        v = [ser.J0_per_Pa, *ser.J_per_Pa, *ser.tau_s][k]
        assert row[4] == pytest.approx(rel * abs(v) if k <= n else 0.0, rel=1e-9, abs=0)
