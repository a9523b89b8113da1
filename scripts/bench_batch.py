#!/usr/bin/env python
"""Benchmark of ``nbvs batch``: a 4 x 4 map of 16 session bags on 1 and 2 local Dask workers.

Writes a map folder of ``--bags`` synthetic session bags (``tests/helpers/map_dir.py``:
the project's BagWriter, Lee-Radok records of ``--duration`` s at 50 kHz), then runs
``nbvs batch MAP --workers N`` for each N of ``--workers`` (the command itself: cluster start,
the analyses, the table and the map report), and prints per N the wall time, the speed-up
over the first N, the median and total per-bag analysis time (the ``analysis_s`` column,
measured inside the task: ``nbvs analyze``'s work on one bag) and the time outside the
analyses (cluster start, scheduling, writing).  Usage:
``PYTHONPATH=. .venv/bin/python scripts/bench_batch.py [--bags 16] [--duration 2] [--workers 1 2]``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bags", type=int, default=16)
    ap.add_argument("--duration", type=float, default=2.0, help="record length per bag (s)")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args()

    # optional 'batch' extra: --help works without it
    import pyarrow.parquet as pq  # noqa: PLC0415

    # after sys.path.insert(ROOT)
    from nbvs_ros.cli import main as nbvs  # noqa: PLC0415
    from tests.helpers.session_bag import write_session_bag  # noqa: PLC0415

    with tempfile.TemporaryDirectory(prefix="bench_batch_") as tmp:
        base = Path(tmp)
        nx = math.ceil(math.sqrt(args.bags))
        t0 = time.perf_counter()
        _write_map(base / "map", args.bags, nx, args.duration, write_session_bag)
        print(
            f"{args.bags} bags of {args.duration:g} s ({nx} x {math.ceil(args.bags / nx)} map) "
            f"written in {time.perf_counter() - t0:.1f} s"
        )
        first = None
        print(
            f"{'workers':>8}{'wall s':>9}{'speed-up':>10}{'median/bag s':>14}"
            f"{'sum/bag s':>11}{'overhead s':>12}"
        )
        for n in args.workers:
            out = base / f"out{n}"
            t0 = time.perf_counter()
            with contextlib.redirect_stdout(io.StringIO()):
                status = nbvs(
                    [
                        "batch",
                        str(base / "map"),
                        "--workers",
                        str(n),
                        "--out",
                        str(out),
                        "--no-progress",
                    ]
                )
            wall = time.perf_counter() - t0
            if status != 0:
                print(f"nbvs batch exited {status}", file=sys.stderr)
                return 1
            costs = pq.read_table(out / "results.parquet").column("analysis_s").to_pylist()
            first = first or wall
            print(
                f"{n:>8}{wall:>9.2f}{first / wall:>10.2f}{statistics.median(costs):>14.3f}"
                f"{sum(costs):>11.2f}{wall - sum(costs) / n:>12.2f}"
            )
    return 0


def _write_map(folder: Path, n: int, nx: int, duration_s: float, write_session_bag) -> None:
    folder.mkdir(parents=True)
    points = []
    for k in range(n):
        pid = f"p{k:03d}"
        write_session_bag(folder / pid, f"s20270101T000000-bench-{pid}", duration_s=duration_s)
        points.append(
            {
                "point": pid,
                "ix": k % nx,
                "iy": k // nx,
                "x_m": (k % nx) * 1e-6,
                "y_m": (k // nx) * 1e-6,
                "bag": pid,
                "status": "done",
            }
        )
    index = {
        "map_id": "bench",
        "grid": [nx, math.ceil(n / nx)],
        "step_m": 1e-6,
        "origin_m": [0.0, 0.0],
        "points": points,
    }
    (folder / "map_index.json").write_text(json.dumps(index))


if __name__ == "__main__":
    sys.exit(main())
