"""``nbvs batch``: per point the numbers of ``nbvs analyze BAG`` (the truth: its --json), on
real Dask workers (a LocalCluster of 1 and 2 processes, and a separately started ``dask
scheduler`` + ``dask worker`` pair); a broken bag fails alone; hostile inputs are one line.

tan(delta) is checked against a second implementation: the complex compliance of the Prony
series, J*(w) = J0 + sum_i J_i j w tau_i / (1 + j w tau_i) (the Fourier-Laplace transform of
J(t) = J0 + sum_i J_i exp(-t/tau_i), paper Eq. 10), tan(delta) = -Im J* / Re J*.
"""

from __future__ import annotations

import json
import math
import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from nbvs_ros.cli import main
from tests.helpers.map_dir import stage_position, write_map
from tests.helpers.session_bag import write_session_bag

ROOT = Path(__file__).resolve().parents[2]
FREQ_HZ = 700.0


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """A 3 x 1 map, a plain bag with a recorded stage position; the analyze JSON of each."""
    base = tmp_path_factory.mktemp("batch")
    m = write_map(base / "bags" / "mapA", "mapA", nx=3, ny=1, step_m=2e-6)
    plain = base / "plain"
    write_session_bag(plain, "s20270101T000009-plain", extra=stage_position(3e-6, -4e-6))
    truth = {}
    for key, bag in [(("mapA", f"p{k:03d}"), m / f"p{k:03d}") for k in range(3)] + [
        (("", "plain"), plain)
    ]:
        out = base / f"{key[1]}.json"
        assert main(["analyze", str(bag), "--no-report", "--json", str(out)]) == 0
        truth[key] = json.loads(out.read_text())
    return {"map": m, "plain": plain, "truth": truth, "base": base}


def _rows(out: Path) -> dict[tuple[str, str], dict]:
    import pyarrow.parquet as pq

    t = pq.read_table(out / "results.parquet").to_pylist()
    return {(r["map_id"], r["point"]): r for r in t}


def _tan_delta(prony: dict, f_Hz: float) -> float:
    w = 2 * math.pi * f_Hz
    J = prony["J0"] + sum(
        Ji * 1j * w * tau / (1 + 1j * w * tau)
        for Ji, tau in zip(prony["J"], prony["tau"], strict=True)
    )
    return -J.imag / J.real


def _check_same_as_analyze(out: Path, inputs) -> None:
    rows = _rows(out)
    assert set(rows) == set(inputs["truth"])
    index = json.loads((inputs["map"] / "map_index.json").read_text())
    place = {("mapA", p["point"]): (p["x_m"], p["y_m"]) for p in index["points"]}
    place[("", "plain")] = (3e-6, -4e-6)  # the recorded /nbvs/stage/position
    for key, a in inputs["truth"].items():
        r = rows[key]
        assert r["status"] == "done", r["error"]
        assert (r["x_m"], r["y_m"]) == place[key]
        for col in (
            "instantaneous_modulus_Pa",
            "relaxed_modulus_Pa",
            "instantaneous_modulus_stderr_Pa",
            "relaxed_modulus_stderr_Pa",
            "instantaneous_modulus_total_stderr_Pa",
            "relaxed_modulus_total_stderr_Pa",
        ):
            assert r[col] == a[col], (key, col)
        p = a["prony"]
        assert r["order"] == a["order"] == len(p["J"])
        assert r["J0_per_Pa"] == p["J0"] and r["J0_stderr_per_Pa"] == p["J0_stderr"]
        for i in range(a["order"]):
            assert r[f"J{i + 1}_per_Pa"] == p["J"][i]
            assert r[f"tau{i + 1}_s"] == p["tau"][i]
            assert r[f"J{i + 1}_stderr_per_Pa"] == p["J_stderr"][i]
            assert r[f"tau{i + 1}_stderr_s"] == p["tau_stderr"][i]
        assert r["warning_codes"] == ",".join(w["code"] for w in a["warnings"])
        assert r["frequency_Hz"] == FREQ_HZ
        assert r["tan_delta"] == pytest.approx(_tan_delta(p, FREQ_HZ), rel=1e-9)
    # the CSV holds the same numbers (repr round-trips)
    import csv

    with (out / "results.csv").open() as fh:
        for c in csv.DictReader(fh):
            r = rows[(c["map_id"], c["point"])]
            assert float(c["instantaneous_modulus_Pa"]) == r["instantaneous_modulus_Pa"]
            assert float(c["tau1_s"]) == r["tau1_s"]


@pytest.mark.parametrize("workers", [1, 2])
def test_batch_equals_analyze_on_local_workers(inputs, tmp_path, workers, capsys):
    out = tmp_path / "out"
    args = [str(inputs["map"]), str(inputs["plain"]), "--workers", str(workers)]
    assert main(["batch", *args, "--out", str(out), "--freq-hz", str(FREQ_HZ)]) == 0
    _check_same_as_analyze(out, inputs)
    text = capsys.readouterr()
    assert "4 done, 0 failed" in text.out and f"{workers} local worker(s)" in text.out
    assert "4/4 bags" in text.err  # the progress line
    page = out / "maps" / "mapA" / "report.html"
    assert page.is_file() and "p002" in page.read_text()
    for png in ("map_E0.png", "map_Einf.png", "map_tan_delta.png"):
        assert (out / "maps" / "mapA" / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_broken_bag_fails_alone(tmp_path, capsys):
    """A bag that cannot be read and a point never acquired: the rest is analysed, exit 1."""
    m = write_map(
        tmp_path / "mapB", "mapB", nx=2, ny=2, broken=("p001",), statuses={"p003": "failed"}
    )
    out = tmp_path / "out"
    assert main(["batch", str(m), "--workers", "2", "--out", str(out), "--no-progress"]) == 1
    rows = _rows(out)
    assert [rows[("mapB", p)]["status"] for p in ("p000", "p001", "p002", "p003")] == [
        "done",
        "failed",
        "done",
        "not_acquired",
    ]
    assert str(m / "p001") in rows[("mapB", "p001")]["error"]
    assert "stage fault" in rows[("mapB", "p003")]["error"]
    assert np.isnan(rows[("mapB", "p001")]["instantaneous_modulus_Pa"])
    text = capsys.readouterr().out
    assert "2 done, 1 failed, 1 not acquired" in text and "exit status 1" in text
    assert "failed: mapB/p001:" in text


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _dask() -> list[str]:
    exe = Path(sys.executable).parent / "dask"
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "dask"]


def _wait_for_line(proc: subprocess.Popen, log: Path, pattern: str, timeout_s: float) -> str:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = re.search(pattern, log.read_text())
        if m:
            return m.group(1) if m.groups() else m.group(0)
        if proc.poll() is not None:
            break
        time.sleep(0.2)
    pytest.fail(f"no {pattern!r} from {proc.args}:\n{log.read_text()[-2000:]}")


def test_batch_through_a_separate_scheduler_and_worker(inputs, tmp_path, capsys):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}  # the workers import this checkout
    procs: list[subprocess.Popen] = []
    try:
        slog = tmp_path / "scheduler.log"
        with slog.open("w") as fh:
            procs.append(
                subprocess.Popen(
                    [*_dask(), "scheduler", "--host", "127.0.0.1", "--port", "0"]
                    + ["--no-dashboard"],
                    stdout=fh,
                    stderr=subprocess.STDOUT,
                    env=env,
                )
            )
        address = _wait_for_line(procs[0], slog, r"Scheduler at:\s+(tcp://[0-9.]+:\d+)", 60)
        wlog = tmp_path / "worker.log"
        with wlog.open("w") as fh:
            procs.append(
                subprocess.Popen(
                    [*_dask(), "worker", address, "--nworkers", "1", "--nthreads", "1"]
                    + ["--no-dashboard"],
                    stdout=fh,
                    stderr=subprocess.STDOUT,
                    env=env,
                )
            )
        _wait_for_line(procs[1], wlog, r"Registered to", 60)
        out = tmp_path / "out"
        args = [str(inputs["map"]), str(inputs["plain"]), "--scheduler", address]
        assert main(["batch", *args, "--out", str(out), "--freq-hz", str(FREQ_HZ)]) == 0
        _check_same_as_analyze(out, inputs)
        assert f"scheduler {address} (1 worker(s))" in capsys.readouterr().out
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


# --------------------------------------------------------------------------- hostile input


def _error(capsys, argv: list[str], code: int = 2) -> str:
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse refuses the flag
        status = exc.code
    assert status == code
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


def test_not_a_bag_nor_a_map(tmp_path, capsys):
    (tmp_path / "x").mkdir()
    err = _error(capsys, ["batch", str(tmp_path / "x"), "--out", str(tmp_path / "o")])
    assert "neither a session bag" in err and "map_index.json" in err
    err = _error(capsys, ["batch", str(tmp_path / "nope"), "--out", str(tmp_path / "o")])
    assert "does not exist" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "index, words",
    [
        ("{not json", "not valid JSON"),
        ('{"grid": [2, 2]}', "no 'points' list"),
        ('{"points": [], "grid": [0, 2]}', "'grid' must be [nx, ny]"),
    ],
)
def test_unusable_map_index(tmp_path, capsys, index, words):
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "map_index.json").write_text(index)
    err = _error(capsys, ["batch", str(tmp_path / "m"), "--out", str(tmp_path / "o")])
    assert words in err


@pytest.mark.parametrize(
    "flags, words",
    [
        (["--workers", "0"], "--workers: 0 is out of range; allowed: 1..64"),
        (["--workers", "two"], "is not a number of workers"),
        (["--workers", "1", "--scheduler", "tcp://127.0.0.1:8786"], "not allowed with"),
        (["--scheduler", "localhost"], "is not a Dask scheduler address"),
        (["--scheduler", "tcp://127.0.0.1:99999"], "is not a Dask scheduler address"),
        (["--freq-hz", "-5"], "--freq-hz"),
        (["--tip-radius", "1"], "tip"),
    ],
)
def test_hostile_flags(inputs, tmp_path, capsys, flags, words):
    err = _error(capsys, ["batch", str(inputs["plain"]), "--out", str(tmp_path / "o"), *flags])
    assert words in err


def test_unreachable_scheduler(inputs, tmp_path, capsys):
    address = f"tcp://127.0.0.1:{_free_port()}"
    argv = ["batch", str(inputs["plain"]), "--scheduler", address, "--out", str(tmp_path / "o")]
    err = _error(capsys, argv)
    assert f"cannot reach the Dask scheduler at {address}" in err and "dask scheduler" in err


def test_existing_results_are_refused_unless_force(inputs, tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "results.csv").write_text("another sample's table\n")
    err = _error(capsys, ["batch", str(inputs["plain"]), "--out", str(out)])
    assert "already holds results.csv" in err and "--force" in err
    assert (out / "results.csv").read_text() == "another sample's table\n"
    (tmp_path / "f").write_text("")
    err = _error(capsys, ["batch", str(inputs["plain"]), "--out", str(tmp_path / "f")])
    assert "is a file, not a folder" in err
    argv = ["batch", str(inputs["plain"]), "--out", str(out), "--force", "--workers", "1"]
    assert main([*argv, "--no-progress"]) == 0
    assert _rows(out)[("", "plain")]["status"] == "done"


def test_a_centred_map_is_drawn_where_its_points_are(tmp_path) -> None:
    """`nbvs map --origin` is the grid's centre: the images must span the points' own x, y
    (a 3x3 map at 1 um around (0, 0) was drawn over [-0.5, 2.5] um)."""
    import json as _json

    from nbvs_ros.io.map_folder import read_map
    from nbvs_ros.report.maps import MapGrid

    pts = [
        {"point": f"p{iy * 3 + ix:03d}", "ix": ix, "iy": iy, "x_m": (ix - 1) * 1e-6,
         "y_m": (iy - 1) * 1e-6, "bag": f"p{iy * 3 + ix:03d}", "status": "done"}
        for iy in range(3) for ix in range(3)
    ]  # fmt: skip
    index = {"map_id": "c", "grid": [3, 3], "step_m": 1e-6, "origin_m": [0.0, 0.0], "points": pts}
    (tmp_path / "map_index.json").write_text(_json.dumps(index))
    info, items = read_map(tmp_path)
    assert info.origin_m == (-1e-6, -1e-6)
    grid = MapGrid(info.map_id, info.nx, info.ny, info.step_m, info.origin_m, info.folder)
    left, right, bottom, top = grid.extent_m
    assert (left, right) == pytest.approx((-1.5e-6, 1.5e-6))
    assert (bottom, top) == pytest.approx((-1.5e-6, 1.5e-6))
