"""``nbvs map``: a small two-material map with approach, kill and resume, hostile flags.

Truths: each point's material is the one the sample file puts at its position (the circle
of radius 0.6 um at the origin holds only the point at x = 0 of the grid x = -2, -1, 0 um);
its moduli are 1/J(0) = 1/(J0 + sum J_i) and 1/J0 of that material's Prony series, written
out here from the file's numbers, not from the code; the stage's printed z.

The map itself is one session-scoped run (tests/helpers/session_fixtures.py ``small_map``):
``--approach`` on a rig whose tip starts 1 um above the surface, SIGKILLed once p001 is done
and resumed; the tests below read what it wrote.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from nbvs_ros.io.map_index import MapError, ascii_summary, grid_points, parse_grid
from nbvs_ros.io.results_table import read_csv_results
from tests.helpers.session_fixtures import run_cli, run_cli_capsys

REPO = Path(__file__).resolve().parents[2]
#: (1/J(0), 1/J0) in Pa of the example's materials, from its Prony numbers
TRUTH = {
    "matrix": (1 / (9.11e-6 - 2.37e-6 - 1.51e-6 - 1.53e-6 - 2.08e-6), 1 / 9.11e-6),
    "inclusion": (1 / (2.6e-6 - 0.68e-6 - 0.43e-6 - 0.44e-6 - 0.49e-6), 1 / 2.6e-6),
}
#: The grid's positions (m) and materials, serpentine order (one row: p000 p001 p002).
POINTS = {"p000": (-2e-6, "matrix"), "p001": (-1e-6, "matrix"), "p002": (0.0, "inclusion")}


def _index(root: Path, map_id: str) -> dict:
    return json.loads((root / "bags" / map_id / "map_index.json").read_text())


def _map(args: list[str], capsys) -> tuple[int, str, str]:
    """``nbvs map ARGS`` in this process (the test chdirs to its tmp dir)."""
    return run_cli_capsys(["map", *args], capsys)


def test_grid_positions_are_centred_serpentine_and_confined() -> None:
    pts = grid_points((3, 2), 1e-6, (1e-5, 0.0))
    assert [p["point"] for p in pts] == ["p000", "p001", "p002", "p005", "p004", "p003"]
    assert [(p["x_m"], p["y_m"]) for p in pts][:2] == [(1e-5 - 1e-6, -0.5e-6), (1e-5, -0.5e-6)]
    with pytest.raises(MapError, match="outside the map travel"):
        grid_points((3, 3), 1e-3, (2e-3, 0.0))
    assert parse_grid("12x1") == (12, 1)


@pytest.mark.parametrize(
    ("flags", "named"),
    [
        (["--grid", "3by3", "--step", "1e-6"], "--grid"),
        (["--grid", "0x3", "--step", "1e-6"], "--grid"),
        (["--grid", "3x3", "--step", "nan"], "--step"),
        (["--grid", "3x3", "--step", "-1e-6"], "--step"),
        (["--grid", "3x3", "--step", "0"], "--step"),
        (["--grid", "3x3", "--step", "1e-6", "--origin", "5e-3,0"], "outside the map travel"),
        (["--grid", "3x3", "--step", "1e-6", "--origin", "1,2,3"], "--origin"),
        (["--grid", "3x3", "--step", "1e-6", "--map-id", "../up"], "map id"),
        (["--grid", "3x3", "--step", "1e-6", "--map-id", "a/b"], "map id"),
        (["--resume", "nope"], "cannot read map index"),
        (["--grid", "3x3"], "--step"),
    ],
)
def test_hostile_flags_are_one_line_and_exit_2(tmp_path, monkeypatch, capsys, flags, named):
    monkeypatch.chdir(tmp_path)
    code, _out, err = _map(flags, capsys)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and named in lines[0], err
    assert not (tmp_path / "bags").exists() or not any((tmp_path / "bags").iterdir())


def test_a_corrupt_index_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    d = tmp_path / "bags" / "m1"
    d.mkdir(parents=True)
    (d / "map_index.json").write_text('{"version": 1, "map_id": "m1", "grid": [3, 3], ')
    code, _out, err = _map(["--resume", "m1"], capsys)
    assert code == 2 and "corrupt" in err and len(err.splitlines()) == 1, err
    (d / "map_index.json").write_text(json.dumps({"version": 1, "map_id": "m1", "grid": [3]}))
    code, _out, err = _map(["--resume", str(d / "map_index.json")], capsys)
    assert code == 2 and "corrupt" in err and len(err.splitlines()) == 1, err


@pytest.mark.ros
@pytest.mark.slow
def test_two_material_map_classifies_and_recovers_moduli_with_warm_start(small_map) -> None:
    root, index, resumed = small_map["root"], small_map["index"], small_map["resumed"]
    assert resumed.code == 0, resumed.output()
    assert resumed.json("map.json")["points"] == index["points"]
    assert [p["point"] for p in index["points"]] == list(POINTS)
    for p in index["points"]:
        x_m, want = POINTS[p["point"]]
        assert (p["x_m"], p["y_m"]) == pytest.approx((x_m, 0.0), abs=1e-12), p
        assert p["status"] == "done" and p["true_material"] == want, p
        assert p["material"] == want, p
        e0, einf = TRUTH[want]
        assert p["instantaneous_modulus_Pa"] == pytest.approx(e0, rel=0.01), p
        assert p["relaxed_modulus_Pa"] == pytest.approx(einf, rel=0.01), p
        bag = Path(p["bag"])
        assert bag == (root / "bags" / "m3" / p["point"]).resolve(), p
        assert (bag / "metadata.yaml").is_file()
    first, second = index["points"][0], index["points"][1]
    assert not first["warm_start"] and second["warm_start"]
    # the neighbour starts from the learned input: fewer MIIC iterations than the cold start
    assert second["iterations"] < first["iterations"], (first, second)
    assert ascii_summary(index).splitlines()[1] == "  m m i"  # the row, the inclusion at x = 0


@pytest.mark.ros
@pytest.mark.slow
def test_map_bags_analyse_and_batch_equals_analyze(small_map, tmp_path) -> None:
    """Each point's bag reads as a session (``nbvs analyze BAG``), and ``nbvs batch`` over the
    map (2 local Dask workers) gives each point's ``nbvs analyze BAG``."""
    index = small_map["index"]
    maps = small_map["root"] / "bags" / "m3"
    args = ["batch", str(maps), "--workers", "2", "--no-progress", "--out", "batch"]
    run = run_cli(args, tmp_path)
    assert run.code == 0, run.output()
    rows = {r["point"]: r for r in read_csv_results(tmp_path / "batch" / "results.csv")}
    assert sorted(rows) == sorted(p["point"] for p in index["points"])
    for p in index["points"]:
        name = f"{p['point']}.json"
        got = run_cli(["analyze", str(p["bag"]), "--json", name, "--no-report"], tmp_path)
        assert got.code == 0, got.output()
        a = got.json(name)
        if p["point"] == "p001":  # the warm-started neighbour's bag, re-analysed
            assert a["instantaneous_modulus_Pa"] == pytest.approx(TRUTH["matrix"][0], rel=0.01)
        row = rows[p["point"]]
        assert row["status"] == "done", row
        for key in ("instantaneous_modulus_Pa", "relaxed_modulus_Pa"):
            assert float(row[key]) == a[key], (p["point"], key)
        assert (float(row["x_m"]), float(row["y_m"])) == (p["x_m"], p["y_m"])
    out = tmp_path / "batch" / "maps" / "m3"
    assert (out / "map_E0.png").is_file() and (out / "report.html").is_file()


@pytest.mark.ros
@pytest.mark.slow
def test_a_killed_map_resumes_without_redoing_finished_points(small_map) -> None:
    before, after, resumed = small_map["before"], small_map["index"], small_map["resumed"]
    done = {p["point"]: p for p in before["points"] if p["status"] == "done"}
    assert set(done) >= {"p000", "p001"}, before
    assert resumed.code == 0, resumed.output()
    assert all(p["status"] == "done" for p in after["points"]), after
    for k, p in done.items():  # untouched: same entry, same bag file
        assert {**after["points"][int(k[1:])], "true_material": ""} == {
            **p,
            "true_material": "",
        }
        assert (Path(p["bag"]) / "metadata.yaml").stat().st_mtime_ns == small_map["mtimes"][k]
    assert f"{3 - len(done)} of 3 points to measure" in resumed.out


#: "at the stage position" off the origin, "on the soft surface" at x = y = 0 (p002)
APPROACH = r"approach: (?:at the stage position|on the soft surface): contact at z = (\S+) m"
WITHDRAW = r"\nwithdraw: withdrawn: stage z from (\S+) to (\S+) m"


@pytest.mark.ros
@pytest.mark.slow
def test_a_map_approaches_and_withdraws_between_points(small_map) -> None:
    """A rig whose tip starts 1 um above the surface: `--approach` withdraws between points
    and approaches each one (without it the learner's hold finds no contact).  The killed
    run measured p000 and p001 (and began p002); the resumed run measured p002 alone."""
    killed, resumed = small_map["killed"].stdout(), small_map["resumed"].out
    found = []
    for text, points in ((killed, 2), (resumed, 1)):
        approaches, withdraws = re.findall(APPROACH, text), re.findall(WITHDRAW, text)
        assert points <= len(approaches) <= 3 and len(withdraws) == points, text[-3000:]
        assert len(approaches) - len(withdraws) <= 1, text[-3000:]
        found += [(approaches, withdraws)]
    assert len(found[1][0]) == 1, resumed[-3000:]  # resumed: one point, one approach
    for approaches, withdraws in found:
        for z in approaches:  # the surface 1 um up the stage z, found at each point
            assert float(z) == pytest.approx(1e-6, abs=20e-9)
        for z_from, z_to in withdraws:
            assert float(z_to) == pytest.approx(float(z_from) - 2e-6, abs=1e-10)  # printed .5g
