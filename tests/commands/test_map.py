"""``nbvs map``: the 3x3 two-material map, warm start, kill and resume, hostile flags.

Truths: each point's material is the one the sample file puts at its position (the circle
of radius 0.6 um at the origin holds only the centre point of a 1 um grid); its moduli are
1/J(0) = 1/(J0 + sum J_i) and 1/J0 of that material's Prony series, written out here from
the file's numbers, not from the code.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
from pathlib import Path

import pytest

from nbvs_ros.commands.map import MapError, ascii_summary, grid_points, parse_grid

from .cli_procs import NBVS, Cli, cli_env

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "config" / "samples" / "two_materials.yaml"
#: (1/J(0), 1/J0) in Pa of the example's materials, from its Prony numbers
TRUTH = {
    "matrix": (1 / (9.11e-6 - 2.37e-6 - 1.51e-6 - 1.53e-6 - 2.08e-6), 1 / 9.11e-6),
    "inclusion": (1 / (2.6e-6 - 0.68e-6 - 0.43e-6 - 0.44e-6 - 0.49e-6), 1 / 2.6e-6),
}
#: A short session: 2 s at a 3 kHz band (the default 4.5 kHz band needs a longer record);
#: learning stops at 2.5 % AC-part E2 (a cold start needs 3 iterations for it, seen 2.0 %
#: at the third; the neighbour's input reaches it at once, seen 1.4 %), so the iteration
#: counts compare the starts rather than the stall rule's reading of noise
FAST = ["--duration", "2", "--cutoff", "3000", "--iterations", "4", "--target-e2", "2.5"]


def _index(root: Path, map_id: str) -> dict:
    return json.loads((root / "bags" / map_id / "map_index.json").read_text())


def _run(args: list[str], cwd: Path, timeout_s: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [NBVS, "map", *args], cwd=cwd, env=cli_env(), capture_output=True, text=True,
        timeout=timeout_s, stdin=subprocess.DEVNULL,
    )  # fmt: skip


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
def test_hostile_flags_are_one_line_and_exit_2(tmp_path, flags, named) -> None:
    r = _run(flags, tmp_path)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0], r.stderr
    assert not (tmp_path / "bags").exists() or not any((tmp_path / "bags").iterdir())


def test_a_corrupt_index_is_one_line_and_exit_2(tmp_path) -> None:
    d = tmp_path / "bags" / "m1"
    d.mkdir(parents=True)
    (d / "map_index.json").write_text('{"version": 1, "map_id": "m1", "grid": [3, 3], ')
    r = _run(["--resume", "m1"], tmp_path)
    assert r.returncode == 2 and "corrupt" in r.stderr and len(r.stderr.splitlines()) == 1
    (d / "map_index.json").write_text(json.dumps({"version": 1, "map_id": "m1", "grid": [3]}))
    r = _run(["--resume", str(d / "map_index.json")], tmp_path)
    assert r.returncode == 2 and "corrupt" in r.stderr and len(r.stderr.splitlines()) == 1


@pytest.mark.ros
@pytest.mark.slow
def test_two_material_3x3_map_classifies_and_recovers_moduli_with_warm_start(tmp_path) -> None:
    r = _run(
        ["--grid", "3x3", "--step", "1e-6", "--sample", str(SAMPLE), "--map-id", "m3",
         "--json", "map.json", *FAST],
        tmp_path, timeout_s=400,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    index = _index(tmp_path, "m3")
    assert json.loads((tmp_path / "map.json").read_text())["points"] == index["points"]
    for p in index["points"]:
        want = "inclusion" if (p["ix"], p["iy"]) == (1, 1) else "matrix"
        assert p["status"] == "done" and p["true_material"] == want, p
        assert p["material"] == want, p
        e0, einf = TRUTH[want]
        assert p["instantaneous_modulus_Pa"] == pytest.approx(e0, rel=0.01), p
        assert p["relaxed_modulus_Pa"] == pytest.approx(einf, rel=0.01), p
        bag = Path(p["bag"])
        assert bag == (tmp_path / "bags" / "m3" / p["point"]).resolve(), p
        assert (bag / "metadata.yaml").is_file()
    first, second = index["points"][0], index["points"][1]
    assert not first["warm_start"] and second["warm_start"]
    # the neighbour starts from the learned input: fewer MIIC iterations than the cold start
    assert second["iterations"] < first["iterations"], (first, second)
    assert "i" in ascii_summary(index).splitlines()[2]  # the centre row shows the inclusion
    # the point's bag reads as a session (nbvs analyze BAG)
    out = subprocess.run(
        [NBVS, "analyze", str(second["bag"]), "--json", str(tmp_path / "a.json")],
        cwd=tmp_path, env=cli_env(), capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    a = json.loads((tmp_path / "a.json").read_text())
    assert a["instantaneous_modulus_Pa"] == pytest.approx(TRUTH["matrix"][0], rel=0.01)

    # nbvs batch over the map (2 local Dask workers) gives each point's `nbvs analyze BAG`
    out = subprocess.run(
        [NBVS, "batch", str(tmp_path / "bags" / "m3"), "--workers", "2", "--no-progress",
         "--out", str(tmp_path / "batch")],
        cwd=tmp_path, env=cli_env(), capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    from nbvs_ros.io.results_table import read_csv_results

    rows = {r["point"]: r for r in read_csv_results(tmp_path / "batch" / "results.csv")}
    assert sorted(rows) == sorted(p["point"] for p in index["points"])
    for p in index["points"]:
        got = subprocess.run(
            [NBVS, "analyze", str(p["bag"]), "--json", str(tmp_path / f"{p['point']}.json")],
            cwd=tmp_path, env=cli_env(), capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert got.returncode == 0, got.stderr[-2000:]
        a = json.loads((tmp_path / f"{p['point']}.json").read_text())
        row = rows[p["point"]]
        assert row["status"] == "done", row
        for key in ("instantaneous_modulus_Pa", "relaxed_modulus_Pa"):
            assert float(row[key]) == a[key], (p["point"], key)
        assert (float(row["x_m"]), float(row["y_m"])) == (p["x_m"], p["y_m"])
    maps = tmp_path / "batch" / "maps" / "m3"
    assert (maps / "map_E0.png").is_file() and (maps / "report.html").is_file()


@pytest.mark.ros
@pytest.mark.slow
def test_a_killed_map_resumes_without_redoing_finished_points(tmp_path) -> None:
    cli = Cli(["map", "--grid", "3x1", "--step", "1e-6", "--map-id", "mk", *FAST], tmp_path)
    try:
        cli.wait_for(r"point p001 done", 300)
        cli.popen.send_signal(signal.SIGKILL)
        cli.wait(30)
    finally:
        cli.close()
    # the launcher died with SIGKILL: its node processes are orphans; stop them
    from .cli_procs import domain_of, kill_domain

    try:
        kill_domain(domain_of(cli, 5))
    except Exception:  # noqa: BLE001 - nothing to clean up
        pass
    before = _index(tmp_path, "mk")
    done = {p["point"]: p for p in before["points"] if p["status"] == "done"}
    assert set(done) >= {"p000", "p001"}, before
    mtimes = {k: (Path(p["bag"]) / "metadata.yaml").stat().st_mtime_ns for k, p in done.items()}
    r = _run(["--resume", "mk"], tmp_path, timeout_s=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    after = _index(tmp_path, "mk")
    assert all(p["status"] == "done" for p in after["points"]), after
    for k, p in done.items():  # untouched: same entry, same bag file
        assert {**after["points"][int(k[1:])], "true_material": ""} == {
            **p,
            "true_material": "",
        }
        assert (Path(p["bag"]) / "metadata.yaml").stat().st_mtime_ns == mtimes[k]
    assert f"{3 - len(done)} of 3 points to measure" in r.stdout


@pytest.mark.ros
@pytest.mark.slow
def test_a_map_approaches_and_withdraws_between_points(tmp_path) -> None:
    """A rig whose tip starts 1 um above the surface: `--approach` withdraws between points
    and approaches each one (without it the learner's hold finds no contact)."""
    rig = tmp_path / "gap.yaml"
    rig.write_text("name: tip 1 um above\napproach:\n  start_gap_m: 1.0e-6\n")
    r = _run(
        ["--grid", "2x1", "--step", "2e-6", "--sample", str(SAMPLE), "--map-id", "ap",
         "--rig-file", str(rig), "--approach", *FAST],
        tmp_path, timeout_s=400,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    approaches = re.findall(r"approach: at the stage position: contact at z = (\S+) m", r.stdout)
    withdraws = re.findall(r"\nwithdraw: withdrawn: stage z from (\S+) to (\S+) m", r.stdout)
    assert len(approaches) == 2 and len(withdraws) == 2, r.stdout[-3000:]
    for z in approaches:  # the surface 1 um up the stage z, found at each point
        assert float(z) == pytest.approx(1e-6, abs=20e-9)
    for z_from, z_to in withdraws:
        assert float(z_to) == pytest.approx(float(z_from) - 2e-6, abs=1e-10)  # printed .5g
    index = _index(tmp_path, "ap")
    for p in index["points"]:  # x = -1 um and +1 um: both in the matrix
        assert p["status"] == "done" and p["material"] == p["true_material"] == "matrix", p
        e0, einf = TRUTH["matrix"]
        assert p["instantaneous_modulus_Pa"] == pytest.approx(e0, rel=0.01), p
        assert p["relaxed_modulus_Pa"] == pytest.approx(einf, rel=0.01), p
