"""The batch results table: a column per Prony term up to the highest order, NaN/null past a
row's own order and for a failed row, the same numbers in Parquet and CSV."""

from __future__ import annotations

import math

import pyarrow.parquet as pq
import pytest

from nbvs_ros.io.results_table import read_csv_results, write_results
from nbvs_ros.report.maps import MapGrid, grid_values


def test_columns_padding_and_round_trip(tmp_path):
    rows = [
        {
            "point": "a",
            "ix": 0,
            "iy": 0,
            "status": "done",
            "order": 1,
            "J0_per_Pa": 1e-6,
            "J1_per_Pa": -2e-7,
            "tau1_s": 1e-3,
            "frequency_in_band": True,
        },
        {
            "point": "b",
            "ix": 1,
            "iy": 0,
            "status": "done",
            "order": 2,
            "J0_per_Pa": 0.1 + 0.2,
            "J1_per_Pa": -1e-7,
            "J2_per_Pa": -3e-7,
            "tau1_s": 2e-4,
            "tau2_s": 5e-3,
        },
        {"point": "c", "status": "failed", "error": 'bad, "quoted"\ttext'},
    ]
    pq_path, csv_path = write_results(rows, tmp_path)
    t = pq.read_table(pq_path)
    names = t.column_names
    assert names.index("J2_per_Pa") < names.index("tau1_s") and "tau3_s" not in names
    got = t.to_pylist()
    assert math.isnan(got[0]["J2_per_Pa"]) and math.isnan(got[2]["J0_per_Pa"])
    assert got[2]["ix"] is None and got[2]["order"] is None
    assert got[1]["J0_per_Pa"] == 0.1 + 0.2  # bit-exact
    c = read_csv_results(csv_path)
    assert [r["point"] for r in c] == ["a", "b", "c"]
    assert float(c[1]["J0_per_Pa"]) == 0.1 + 0.2 and c[2]["ix"] == ""
    assert c[2]["error"] == 'bad, "quoted"\ttext' and c[0]["frequency_in_band"] == "true"
    assert not list(tmp_path.glob(".*.tmp"))


def test_grid_values_puts_each_point_in_its_cell():
    grid = MapGrid("m", nx=3, ny=2, step_m=1e-6)
    rows = [
        {"ix": 2, "iy": 1, "status": "done", "v": 5.0},
        {"ix": 0, "iy": 0, "status": "done", "v": 1.0},
        {"ix": 1, "iy": 0, "status": "failed", "v": 9.0},
        {"ix": 7, "iy": 0, "status": "done", "v": 9.0},  # outside the grid
    ]
    v = grid_values(rows, "v", grid)
    assert v.shape == (2, 3) and v[1, 2] == 5.0 and v[0, 0] == 1.0
    assert int((~(v == v)).sum()) == 4  # NaN elsewhere (failed point included)
    assert grid.extent_m == pytest.approx((-0.5e-6, 2.5e-6, -0.5e-6, 1.5e-6), rel=1e-12)
