"""``nbvs map``: a viscoelastic map, one NBVS session per point of a stage grid.

The graph is launched once (simulated, like ``nbvs demo``); the points are visited row by
row in serpentine order (each point is a stage neighbour of the one before).  At each point
the stage moves laterally to (x, y) (``/nbvs/stage/move``), the session learns (MIIC),
replays on the hard reference and estimates; the input learned at the previous point is the
next point's starting input (warm start: fewer iterations; the first point of a run and a
point after a failure start cold).  Point ``p<k>`` (k = iy * nx + ix, 3 digits) is session
``<map id>.p<k>``, recorded in ``<bag root>/<map id>/p<k>/``; the map index
``<bag root>/<map id>/map_index.json`` is rewritten atomically after every point (see
:func:`new_index`), so an interrupted map (Ctrl-C, SIGKILL, a dead node) resumes with
``nbvs map --resume MAP_ID`` (or the index's path), which redoes only the points not
``done`` (a partial bag of such a point is moved to ``<map id>/.attempts/``).

Positions: point (ix, iy) is at origin + ((ix - (nx - 1)/2) step, (iy - (ny - 1)/2) step):
``--origin`` is the grid's centre, in the stage frame (m).  Every point must lie within
``MAP_TRAVEL_M`` of the stage origin (the soft sample; the hard reference is at x = 5 mm).

With ``--sample FILE`` (a sample map, :mod:`nbvs_ros.io.sample_map`) the simulated plant's
material follows the stage, and every point is classified: the sample's material whose
moduli (1/J(0), 1/J0) are nearest the measured ones in log distance (``material``), beside
the material the file puts there (``true_material``).
"""

from __future__ import annotations

import argparse
import datetime as dt
import functools
import json
import os
import shutil
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..io.map_index import (
    INDEX_NAME,
    MapError,
    ascii_summary,
    check_map_id,
    classify,
    load_index,
    new_index,
    parse_grid,
    parse_origin,
    parse_step,
    write_index,
)
from ..launch import start_graph, stop_graph
from ..procs import ProcessGroup, allocate_domain_id, default_discovery, interrupt_on_termination
from . import flags, rigs
from .output import print_iteration


# -- the command ------------------------------------------------------------------------------
def register(sub) -> None:
    p = sub.add_parser(
        "map",
        help="a viscoelastic map: one simulated session per point of a stage grid (resumable)",
    )
    p.add_argument("--grid", default=None, metavar="NXxNY", help="points in x and y, e.g. 3x3")
    p.add_argument("--step", default=None, metavar="M", help="point spacing (m), e.g. 1e-6")
    p.add_argument(
        "--origin", default="0,0", metavar="X,Y", help="the grid's centre, stage frame (m)"
    )
    p.add_argument("--map-id", default=None, help="map id (default: from the time)")
    p.add_argument(
        "--resume",
        default=None,
        metavar="MAP_ID|INDEX",
        help="finish an interrupted map: only its pending and failed points are measured",
    )
    p.add_argument(
        "--sample", type=Path, default=None, metavar="FILE",
        help="heterogeneous simulated sample (config/samples/two_materials.yaml)",
    )  # fmt: skip
    p.add_argument("--bag-root", type=Path, default=Path("bags"), help="bags directory")
    p.add_argument("--config-dir", type=Path, default=None, help="params YAML directory")
    p.add_argument("--json", type=Path, default=None, help="write the map summary")
    p.add_argument("--log", type=Path, default=None, help="node log file")
    flags.add_learning_flags(p)
    p.add_argument("--no-warm-start", action="store_true", help="every point starts cold")
    p.add_argument(
        "--approach",
        action="store_true",
        help="withdraw between points and approach each one to the preload (the stage's z "
        "axis and probe_controller; needed when the tip starts above the surface)",
    )
    flags.add_trajectory_flags(p)
    flags.add_rig_file_flag(p)
    p.set_defaults(func=run_map)


#: The flags stored in the index's settings and restored by --resume.
SETTINGS = (
    "iterations", "target_e2", "order", "method", "seed", "no_warm_start", "kind", "rms",
    "preload", "duration", "cutoff", "sample_rate", "f_min", "force_preload", "approach",
)  # fmt: skip


def _prepare(args: argparse.Namespace) -> tuple[dict, Path]:
    """The index (new, or loaded for --resume) and its path; MapError / ValueError."""
    if args.resume is not None:
        given = Path(args.resume)
        if given.suffix == ".json" or given.is_file():
            path = given
        else:
            path = args.bag_root / check_map_id(args.resume) / INDEX_NAME
        index = load_index(path)
        for k, v in index["settings"].items():
            if k in SETTINGS:
                setattr(args, k, v)
        for key in ("rig_file", "config_dir"):
            if index["settings"].get(key):
                setattr(args, key, Path(index["settings"][key]))
        args.sample = Path(index["sample"]) if index["sample"] else None
        if path.parent.name != index["map_id"]:
            raise MapError(f"map index {path} is of map {index['map_id']!r}, not of its folder")
        args.bag_root = path.parent.parent
        return index, path
    if args.grid is None or args.step is None:
        raise MapError("give --grid NXxNY and --step M (or --resume MAP_ID)")
    grid, step, origin = parse_grid(args.grid), parse_step(args.step), parse_origin(args.origin)
    map_id = check_map_id(args.map_id) if args.map_id else _map_id()
    sample = ""
    if args.sample is not None:
        # Lazy (as in _materials): the sample map's materials load numba, which `nbvs --help`
        # must not pay for.
        from ..io.sample_map import load_sample_map

        load_sample_map(args.sample)  # SampleMapError (a ValueError): one line
        sample = str(args.sample.resolve())
    settings = {k: getattr(args, k) for k in SETTINGS}
    if args.rig_file is not None:
        settings["rig_file"] = str(args.rig_file.resolve())
    if args.config_dir is not None:
        settings["config_dir"] = str(args.config_dir.resolve())
    path = args.bag_root / map_id / INDEX_NAME
    if path.exists():
        raise MapError(f"map {map_id} exists ({path}); resume it with --resume {map_id}")
    index = new_index(map_id, grid, step, origin, sample, settings)
    return index, path


def _map_id() -> str:
    now = dt.datetime.now(dt.UTC)
    return f"map{now:%Y%m%dT%H%M%S}-{os.getpid()}"


def _materials(index: dict):
    if not index["sample"]:
        return None, {}
    from ..io.sample_map import load_sample_map

    sm = load_sample_map(index["sample"])
    mods = {n: (m.instantaneous_modulus_Pa, m.relaxed_modulus_Pa) for n, m in sm.materials.items()}
    return sm, mods


def run_map(args: argparse.Namespace) -> int:
    try:
        index, path = _prepare(args)
        request = flags.trajectory_request(args)
        overrides = flags.trajectory_overrides(request, args.config_dir, args.force_preload)
        rig = rigs.load_rig(args.rig_file)
        sample_map, materials = _materials(index)
    except ValueError as exc:  # MapError, SampleMapError, RigFileError, trajectory settings
        print(f"error: {flags.flag_names(str(exc))}", file=sys.stderr)
        return 2
    map_dir = path.parent.resolve()
    map_id = index["map_id"]
    todo = [p for p in index["points"] if p["status"] != "done"]
    try:
        write_index(path, index)
        for p in todo:  # a partial bag of a point to redo goes aside, never overwritten
            bag = map_dir / p["point"]
            if bag.exists():
                aside = map_dir / ".attempts" / f"{p['point']}-{time.time_ns()}"
                aside.parent.mkdir(parents=True, exist_ok=True)
                shutil.move(str(bag), str(aside))
    except OSError as exc:
        print(f"error: cannot write the map under {map_dir}: {exc}", file=sys.stderr)
        return 2
    print(
        f"nbvs map {map_id}: {len(todo)} of {len(index['points'])} points to measure; index {path}",
        flush=True,
    )
    if sample_map is not None:
        for p in index["points"]:
            p["true_material"] = sample_map.material_at(p["x_m"], p["y_m"]).name
    overrides = rigs.merge(
        rig.overrides if rig is not None else {},
        overrides,
        {"recorder": {"bag_root": str(map_dir.parent)}},
        {"sim_plant": {"sample_map_file": index["sample"]}} if index["sample"] else {},
    )
    log_path = args.log or map_dir / "nbvs-map-nodes.log"
    log = log_path.open("a")
    lock = threading.Lock()

    def sink(line: str) -> None:
        with lock:
            log.write(line + "\n")
            log.flush()
        if "[ERROR]" in line or "Traceback" in line:
            print(line, file=sys.stderr, flush=True)

    interrupt_on_termination()
    default_discovery()
    code = 0
    try:
        lease = allocate_domain_id()
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    with lease:
        print(f"nbvs map {map_id}: simulated graph on DDS domain {lease.domain_id}", flush=True)
        try:
            group = start_graph(
                lease.domain_id,
                sim=True,
                config_dir=args.config_dir,
                sink=sink,
                overrides=rigs.for_rig_nodes(overrides, "sim"),
                overrides_dir=map_dir / "params",
            )
        except (OSError, ValueError, RuntimeError) as exc:
            log.close()
            print(f"error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            log.close()
            return 130
        try:
            code = _measure_points(args, index, path, todo, materials, lease.domain_id, group)
        finally:
            try:
                stop_graph(group)
            finally:
                log.close()
    print(ascii_summary(index), flush=True)
    if args.json is not None:
        try:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps({**index, "index": str(path)}, indent=2) + "\n")
        except OSError as exc:
            print(f"error: cannot write {args.json}: {exc}", file=sys.stderr)
            code = code or 1
    return code


def _measure_points(
    args: argparse.Namespace,
    index: dict,
    path: Path,
    todo: list[dict],
    materials: dict,
    domain_id: int,
    group: ProcessGroup,
) -> int:
    """Every point of ``todo`` in order, the index rewritten after each; the exit status."""
    # Heavy lazy imports (rclpy): `nbvs --help` does not load them.
    from ..session import SessionClient
    from ..session.host import spun_node
    from ..session.liveness import process_watch

    map_id = index["map_id"]
    code = 0
    warm = None  # the input learned at the previous point
    with spun_node(domain_id, "nbvs_map") as node:
        try:
            client = SessionClient(node, process_watch(group), say=lambda s: print(s, flush=True))
            save = functools.partial(write_index, path, index)
            for p in todo:
                warm = _measure_point(client, args, map_id, p, warm, materials, save)
                code = code or (1 if p["status"] == "failed" else 0)
        except KeyboardInterrupt:
            print(
                f"error: interrupted; resume with `nbvs map --resume {map_id} --bag-root "
                f"{path.parent.parent}`",
                file=sys.stderr,
                flush=True,
            )
            code = 130
    return code


def _measure_point(
    client: Any,
    args: argparse.Namespace,
    map_id: str,
    p: dict,
    warm: Any,
    materials: dict,
    save: Callable[[], None],
) -> Any:
    """Measure point ``p``, update its index entry and ``save`` the index; the input it
    learned (the next point's warm start), None after a failure."""
    from ..session import SessionError  # heavy lazy import (rclpy), as in _measure_points

    opts = flags.session_options(args, session_id=f"{map_id}.{p['point']}")
    opts.position_m = (p["x_m"], p["y_m"])
    opts.bag_group = map_id
    opts.approach = bool(getattr(args, "approach", False))
    opts.initial_input = None if args.no_warm_start else warm
    print(
        f"\npoint {p['point']} at x={p['x_m']:g}, y={p['y_m']:g} m"
        + (" (warm start)" if opts.initial_input is not None else " (cold start)"),
        flush=True,
    )
    t0 = time.monotonic()
    client.stage, client.bag, client.learned_input = {}, "", None
    try:
        result = client.run(opts, print_iteration)
    except SessionError as exc:
        p.update(status="failed", error=str(exc), bag=client.bag or "")
        p["wall_time_s"] = time.monotonic() - t0
        save()
        print(f"point {p['point']} failed: {exc}", file=sys.stderr, flush=True)
        return None
    e0, einf = result["instantaneous_modulus_Pa"], result["relaxed_modulus_Pa"]
    p.update(
        status="done",
        error="",
        bag=result.get("bag", ""),
        iterations=len(result["miic"]["iterations"]),
        warm_start=opts.initial_input is not None,
        instantaneous_modulus_Pa=e0,
        relaxed_modulus_Pa=einf,
        material=classify((e0, einf), materials) if materials else "",
        wall_time_s=time.monotonic() - t0,
    )
    save()
    print(
        f"point {p['point']} done: 1/J(0) {e0:.4g} Pa, 1/J0 {einf:.4g} Pa in "
        f"{p['iterations']} iterations" + (f" -> {p['material']}" if p["material"] else ""),
        flush=True,
    )
    return client.learned_input
