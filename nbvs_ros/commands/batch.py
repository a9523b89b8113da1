"""``nbvs batch BAG_OR_MAP_DIR... --out DIR``: re-analyse many bags as Dask tasks.

Each argument is a session bag (a folder with ``metadata.yaml``) or a map folder (with
``map_index.json``, one bag per point, as ``nbvs map`` writes it).  Every bag is analysed
exactly as ``nbvs analyze BAG`` does (the same function, the same options: recorded settings
unless overridden), one Dask task per bag, on a local cluster of ``--workers`` processes or
on a running scheduler (``--scheduler tcp://host:8786``; its workers need nbvs_ros and must
see the bag paths).  The results are one table, ``results.parquet`` and ``results.csv`` in
``--out`` (one row per point), and for each map the modulus and tan(delta) images with an
HTML map report in ``--out/maps/<map id>/``.  A bag that cannot be analysed is a row with
status ``failed`` and its error; the others go on; the exit status is then 1.  Bad input
(paths, flags, an unreachable scheduler) prints one ``error: ...`` line, exit status 2.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import time
from dataclasses import asdict
from pathlib import Path

from ..io.map_folder import BatchInputError, BatchItem, MapInfo, discover
from ..io.out_folder import output_folder_problem
from ..io.results_table import RESULT_FILES, write_results
from . import argtypes
from .analyze import ANALYSIS_OPTIONS, add_analysis_options

EXIT_FAILED_POINTS = 1
EXIT_INPUT_ERROR = 2
#: Seconds to wait for a ``--scheduler`` to answer.
CONNECT_TIMEOUT_S = 5.0
#: Default tan(delta) frequency (Hz): inside the paper's 6 Hz - 4.5 kHz band.
DEFAULT_FREQ_HZ = 1000.0
MAX_WORKERS = 64
_ADDRESS = re.compile(r"^(tcp|tls)://(\[[0-9a-fA-F:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$")


def default_workers() -> int:
    """Local workers by default: the CPU count, 1..8."""
    return max(1, min(8, os.cpu_count() or 1))


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``batch`` sub-command to an argparse ``subparsers`` object."""
    p = subparsers.add_parser(
        "batch",
        help="re-analyse many bags or maps as Dask tasks into one results table",
        description=__doc__.split("\n\n")[0],
    )
    add_arguments(p)
    p.set_defaults(func=run)
    return p


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "inputs",
        nargs="+",
        metavar="BAG_OR_MAP_DIR",
        help="session bag folders (metadata.yaml) and/or map folders (map_index.json)",
    )
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=argtypes.int_in(1, MAX_WORKERS, "a number of workers"),
        default=None,
        metavar="N",
        help=f"local Dask worker processes, 1..{MAX_WORKERS} (default: the CPU count, at most 8)",
    )
    where.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="a running Dask scheduler, e.g. tcp://127.0.0.1:8786 (connected to, never "
        "started; its workers need nbvs_ros and must see the bag paths)",
    )
    parser.add_argument(
        "--out", type=Path, required=True, metavar="DIR", help="output folder (created)"
    )
    parser.add_argument(
        "--force", action="store_true", help="overwrite the results already in --out"
    )
    parser.add_argument(
        "--freq-hz",
        type=argtypes.float_in(1e-3, 1e7, "Hz"),
        default=DEFAULT_FREQ_HZ,
        metavar="HZ",
        help=f"frequency of the tan(delta), E', E'' columns and map (default {DEFAULT_FREQ_HZ:g})",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress line on stderr")
    add_analysis_options(parser)


# --------------------------------------------------------------------------- the task


def _stage_position(bag: Path) -> tuple[float, float]:
    """(x, y) in m of the last recorded /nbvs/stage/position on the soft sample, else NaN."""
    from ..bag import BagError, BagReader
    from ..graph import Topics

    try:
        reader = BagReader(bag, warn=False)
        xy = (math.nan, math.nan)
        for _topic, _t, msg in reader.deserialized(Topics.STAGE_POSITION):
            if getattr(msg.header, "frame_id", "") in ("soft", ""):
                xy = (float(msg.point.x), float(msg.point.y))
        return xy
    except (BagError, OSError, ValueError, AttributeError):
        return (math.nan, math.nan)


def analyze_point(item: dict, options: dict, frequency_Hz: float) -> dict:
    """The Dask task: ``nbvs analyze BAG`` of one point, as a results-table row.

    ``item``: a :class:`BatchItem` as a dict; ``options``: the ANALYSIS_OPTIONS values.  An
    analysis error is the row's ``error`` (status ``failed``), never an exception.
    """
    from ..bag import BagError
    from .analyze import analyze_bag

    row = _base_row(item)
    t0 = time.perf_counter()
    bag = Path(item["bag"])
    try:
        result, loaded = analyze_bag(bag, argparse.Namespace(**options))
        row.update(result_columns(result, frequency_Hz))
        row["session_id"] = loaded.session.session_id
        row["bag_warnings"] = " | ".join(loaded.warnings)
        row["status"] = "done"
        if item.get("map_id") == "":
            row["x_m"], row["y_m"] = _stage_position(bag)
    except (BagError, ValueError, OSError) as exc:
        row.update(status="failed", error=_one_line(str(exc)))
    except Exception as exc:  # noqa: BLE001  # a bug on one bag must not stop the others
        row.update(status="failed", error=_one_line(f"{type(exc).__name__}: {exc}"))
    row["analysis_s"] = time.perf_counter() - t0
    return row


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _base_row(item: dict) -> dict:
    return {
        "map_id": item["map_id"],
        "point": item["point"],
        "ix": item["ix"],
        "iy": item["iy"],
        "x_m": item["x_m"],
        "y_m": item["y_m"],
        "bag": item["bag"],
        "status": item["acquisition"],
        "error": item["error"],
    }


def result_columns(result, frequency_Hz: float) -> dict:
    """The table columns of one AnalysisResult (moduli, Prony terms, E', E'', tan(delta))."""
    s = result.series
    b = result.budget
    out: dict = {
        "instantaneous_modulus_Pa": result.instantaneous_modulus_Pa,
        "instantaneous_modulus_stderr_Pa": result.instantaneous_modulus_stderr_Pa,
        "relaxed_modulus_Pa": result.relaxed_modulus_Pa,
        "relaxed_modulus_stderr_Pa": result.relaxed_modulus_stderr_Pa,
        "instantaneous_modulus_total_stderr_Pa": (
            None if b is None else b.instantaneous_modulus_total_stderr_Pa
        ),
        "relaxed_modulus_total_stderr_Pa": None if b is None else b.relaxed_modulus_total_stderr_Pa,
        "order": int(result.fit.order),
        "method": result.fit.method,
        "J0_per_Pa": s.J0_per_Pa,
        "J0_stderr_per_Pa": s.J0_stderr,
    }
    for i in range(s.order):
        out[f"J{i + 1}_per_Pa"] = float(s.J_per_Pa[i])
        out[f"J{i + 1}_stderr_per_Pa"] = None if s.J_stderr is None else s.J_stderr[i]
        out[f"tau{i + 1}_s"] = float(s.tau_s[i])
        out[f"tau{i + 1}_stderr_s"] = None if s.tau_stderr is None else s.tau_stderr[i]
    dm = result.dynamic_moduli([frequency_Hz])
    lo, hi = result.spectrum.band_Hz

    def first(a) -> float | None:
        return None if a is None else float(a[0])

    out.update(
        frequency_Hz=float(frequency_Hz),
        frequency_in_band=bool(lo <= frequency_Hz <= hi),
        storage_modulus_Pa=first(dm.storage_Pa),
        loss_modulus_Pa=first(dm.loss_Pa),
        tan_delta=first(dm.tan_delta),
        tan_delta_stderr=first(dm.tan_delta_stderr),
        band_low_Hz=float(lo),
        band_high_Hz=float(hi),
        rms_residual=result.fit.rms_residual,
        n_warnings=len(result.warnings),
        warning_codes=",".join(w.code for w in result.warnings),
        warnings=" | ".join(w.message for w in result.warnings),
    )
    return out


# --------------------------------------------------------------------------- the run


def out_problem(folder: Path, force: bool) -> str | None:
    """Why ``--out folder`` cannot take the results (one line with the fix), else None."""
    return output_folder_problem("--out", folder, RESULT_FILES, force, "the results")


def scheduler_problem(address: str) -> str | None:
    """Why ``--scheduler address`` is not a scheduler address, else None."""
    m = _ADDRESS.match(address)
    if m is None or not 0 < int(m.group(3)) < 65536:
        return (
            f"--scheduler {address!r} is not a Dask scheduler address: pass "
            "tcp://HOST:PORT (e.g. tcp://127.0.0.1:8786, as `dask scheduler` prints it)"
        )
    return None


def _options(args: argparse.Namespace) -> dict:
    return {name: getattr(args, name) for name in ANALYSIS_OPTIONS}


def _check_options(args: argparse.Namespace) -> None:
    """The indenter options are valid (else every task would fail the same way)."""
    from ..core.model.indenter import Indenter
    from .analyze import _indenter

    _indenter(args, Indenter())


class _Progress:
    """One self-overwriting line on stderr: done/total, failed, elapsed."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.enabled, self.t0 = total, enabled, time.monotonic()
        self.done = self.failed = 0

    def update(self, row: dict) -> None:
        self.done += 1
        self.failed += row.get("status") == "failed"
        if not self.enabled:
            return
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        sys.stderr.write(
            f"\rbatch [{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} bags"
            + (f", {self.failed} failed" if self.failed else "")
            + f", {time.monotonic() - self.t0:.1f} s"
        )
        if self.done == self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _client(args: argparse.Namespace):
    """(Client, cluster or None, description); BatchInputError when none can be had."""
    import logging

    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise BatchInputError(
            "dask/distributed is not installed: run scripts/bootstrap.py (requirements.lock) "
            "or `pip install nbvs_ros[batch]`"
        ) from None

    if args.scheduler:
        try:
            client = Client(args.scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise BatchInputError(
                f"cannot reach the Dask scheduler at {args.scheduler} within "
                f"{CONNECT_TIMEOUT_S:g} s ({type(exc).__name__}): start one (`dask scheduler`, "
                "then `dask worker ADDRESS`) or drop --scheduler for local workers"
            ) from None
        try:
            client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
        except TimeoutError:
            client.close()
            raise BatchInputError(
                f"the Dask scheduler at {args.scheduler} has no workers (none joined within "
                f"{CONNECT_TIMEOUT_S:g} s): start some with `dask worker {args.scheduler}`"
            ) from None
        n = len(client.scheduler_info(n_workers=-1).get("workers", {}))
        return client, None, f"scheduler {args.scheduler} ({n} worker(s))"
    n = args.workers or default_workers()
    cluster = LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    return Client(cluster), cluster, f"{n} local worker(s)"


def run_batch(
    items: list[BatchItem], options: dict, frequency_Hz: float, client, progress: bool
) -> list[dict]:
    """Analyse ``items`` on ``client``'s workers; the rows in the order of ``items``."""
    from distributed import as_completed

    rows: list[dict | None] = [None] * len(items)
    futures = {}
    todo = [(k, it) for k, it in enumerate(items) if it.acquisition == "done"]
    bar = _Progress(len(todo), progress)
    for k, it in enumerate(items):
        if it.acquisition != "done":
            rows[k] = _base_row(asdict(it))
    for k, it in todo:
        fut = client.submit(analyze_point, asdict(it), options, frequency_Hz, pure=False)
        futures[fut] = k
    for fut in as_completed(list(futures)):
        k = futures[fut]
        try:
            row = fut.result()
        except Exception as exc:  # noqa: BLE001  # e.g. the worker died (KilledWorker)
            row = _base_row(asdict(items[k]))
            row.update(status="failed", error=_one_line(f"{type(exc).__name__}: {exc}"))
        rows[k] = row
        bar.update(row)
        fut.release()
    return [r for r in rows if r is not None]


def run(args: argparse.Namespace) -> int:
    """Run ``batch``; exit status 0 (all done), 1 (some points failed), 2 (bad input)."""
    started = time.monotonic()
    try:
        problem = out_problem(args.out, args.force)
        if problem is None and args.scheduler:
            problem = scheduler_problem(args.scheduler)
        if problem is not None:
            raise BatchInputError(problem)
        _check_options(args)
        items, maps = discover(args.inputs)
    except (BatchInputError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT_ERROR
    try:
        client, cluster, where = _client(args)
    except BatchInputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT_ERROR
    try:
        rows = run_batch(items, _options(args), args.freq_hz, client, progress=not args.no_progress)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return _write_outputs(args, rows, maps, where, time.monotonic() - started)


def _write_outputs(
    args: argparse.Namespace, rows: list[dict], maps: list[MapInfo], where: str, wall_s: float
) -> int:
    from ..report.maps import MapGrid, build_map_report

    try:
        written = write_results(rows, args.out)
        pages = []
        for m in maps:
            grid = MapGrid(m.map_id, m.nx, m.ny, m.step_m, m.origin_m, m.folder)
            mine = [r for r in rows if r["map_id"] == m.map_id]
            pages.append(
                build_map_report(grid, mine, args.out / "maps" / _safe(m.map_id), args.freq_hz)
            )
    except OSError as exc:
        print(
            f"error: cannot write the results to {exc.filename or args.out}: "
            f"{exc.strerror or exc}: pass --out a folder you can write",
            file=sys.stderr,
        )
        return EXIT_INPUT_ERROR
    done = [r for r in rows if r["status"] == "done"]
    failed = [r for r in rows if r["status"] == "failed"]
    skipped = len(rows) - len(done) - len(failed)
    for r in failed:
        name = f"{r['map_id']}/{r['point']}" if r["map_id"] else r["point"]
        print(f"failed: {name}: {r['error']}")
    for f in written + pages:
        print(f"wrote: {f}")
    print(
        f"batch: {len(rows)} point(s): {len(done)} done, {len(failed)} failed"
        + (f", {skipped} not acquired" if skipped else "")
        + f"; {wall_s:.1f} s on {where}"
        + (" -> exit status 1 (see the failed rows)" if failed else "")
    )
    return EXIT_FAILED_POINTS if failed else 0


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name) or "map"


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry point: ``python -m nbvs_ros.commands.batch ...``."""
    parser = argparse.ArgumentParser(prog="nbvs batch", description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
