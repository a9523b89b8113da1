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
import math
import os
import re
import shutil
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import NbvsError
from ..ids import InvalidIdError, check_id
from ..launch import start_graph, stop_graph
from ..procs import ProcessGroup, allocate_domain_id, default_discovery, interrupt_on_termination
from . import flags, rigs
from .output import print_iteration

#: Every map point lies within this distance (m) of the stage origin in x and y: the soft
#: sample's neighbourhood (the simulated hard reference starts at x = 2.5 mm).
MAP_TRAVEL_M = 2.0e-3
#: Longest map id (the session id is ``<map id>.p<k>``, plus the learner's run suffixes).
MAX_MAP_ID_LEN = 64
#: Largest grid side.
MAX_GRID = 100
INDEX_NAME = "map_index.json"
INDEX_VERSION = 1
STATUSES = ("pending", "done", "failed")
_GRID_RE = re.compile(r"([0-9]{1,3})[xX]([0-9]{1,3})")


class MapError(NbvsError, ValueError):
    """Bad map settings or a corrupt index: one line naming the problem and the fix."""


# -- flags ------------------------------------------------------------------------------------
def parse_grid(text: str) -> tuple[int, int]:
    m = _GRID_RE.fullmatch(text.strip())
    if m is None:
        raise MapError(f"--grid {text!r} is not NXxNY (e.g. 3x3); give two integers 1..{MAX_GRID}")
    nx, ny = int(m.group(1)), int(m.group(2))
    if not (1 <= nx <= MAX_GRID and 1 <= ny <= MAX_GRID):
        raise MapError(f"--grid {text!r}: each side must be 1..{MAX_GRID} points")
    return nx, ny


def parse_step(text: str) -> float:
    try:
        step = float(text)
    except ValueError:
        raise MapError(f"--step {text!r} is not a number; give the point spacing in m") from None
    if not math.isfinite(step) or step <= 0:
        raise MapError(f"--step {text!r} must be finite and > 0 m; give the point spacing in m")
    return step


def parse_origin(text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        x, y = float(parts[0]), float(parts[1])
    except ValueError:
        raise MapError(
            f"--origin {text!r} is not X,Y; give the grid centre in m, e.g. 0,0"
        ) from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise MapError(f"--origin {text!r} must be finite; give the grid centre in m")
    return x, y


def check_map_id(text: str) -> str:
    try:
        return check_id(text, "map id", MAX_MAP_ID_LEN)
    except InvalidIdError as exc:
        raise MapError(str(exc)) from None


def grid_points(grid: tuple[int, int], step_m: float, origin_m: tuple[float, float]) -> list[dict]:
    """The points in visiting order (serpentine rows), each pending; MapError off travel."""
    nx, ny = grid
    out = []
    for iy in range(ny):
        row = range(nx) if iy % 2 == 0 else range(nx - 1, -1, -1)
        for ix in row:
            x = origin_m[0] + (ix - (nx - 1) / 2) * step_m
            y = origin_m[1] + (iy - (ny - 1) / 2) * step_m
            if abs(x) > MAP_TRAVEL_M or abs(y) > MAP_TRAVEL_M:
                raise MapError(
                    f"point ({ix}, {iy}) at x={x:g}, y={y:g} m is outside the map travel "
                    f"(|x|, |y| <= {MAP_TRAVEL_M:g} m around the soft sample); move --origin "
                    "or shrink --grid / --step"
                )
            out.append(_pending(f"p{iy * nx + ix:03d}", ix, iy, x, y))
    return out


def _pending(pid: str, ix: int, iy: int, x: float, y: float) -> dict:
    return {
        "point": pid, "ix": ix, "iy": iy, "x_m": x, "y_m": y, "bag": "", "status": "pending",
        "error": "", "iterations": 0, "warm_start": False, "instantaneous_modulus_Pa": None,
        "relaxed_modulus_Pa": None, "material": "", "true_material": "", "wall_time_s": 0.0,
    }  # fmt: skip


# -- the index --------------------------------------------------------------------------------
def new_index(map_id: str, grid, step_m: float, origin_m, sample: str, settings: dict) -> dict:
    """The map index: what the map is and where each point stands.

    ``{version, map_id, grid: [nx, ny], step_m, origin_m: [x, y], sample (absolute path or
    ''), settings (the flags that shape each session: resumed with the same), points:
    [{point, ix, iy, x_m, y_m, bag, status: pending|done|failed, error, iterations,
    warm_start, instantaneous_modulus_Pa, relaxed_modulus_Pa, material, true_material,
    wall_time_s}]}`` with points in visiting order.
    """
    return {
        "version": INDEX_VERSION,
        "map_id": map_id,
        "grid": list(grid),
        "step_m": step_m,
        "origin_m": list(origin_m),
        "sample": sample,
        "settings": settings,
        "points": grid_points(grid, step_m, origin_m),
    }


def write_index(path: Path, index: dict) -> None:
    """Atomic: a crash leaves the old index or the new one, never half of one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with tmp.open("w") as f:
        f.write(json.dumps(index, indent=2) + "\n")
        f.flush()
        os.fsync(f.fileno())
    tmp.replace(path)


def load_index(path: Path) -> dict:
    """Read and check an index; MapError (one line) when it is missing or corrupt."""
    try:
        data = json.loads(path.read_text())
    except OSError as exc:
        raise MapError(
            f"cannot read map index {path} ({exc.strerror or exc}); give a map id under "
            "--bag-root or the index's path"
        ) from None
    except ValueError as exc:
        raise MapError(f"map index {path} is not valid JSON ({exc}); it is corrupt") from None
    try:
        if not isinstance(data, dict) or data.get("version") != INDEX_VERSION:
            raise ValueError(f"not a version-{INDEX_VERSION} map index")
        check_map_id(data["map_id"])
        grid = tuple(data["grid"])
        if len(grid) != 2 or not all(isinstance(g, int) and 1 <= g <= MAX_GRID for g in grid):
            raise ValueError(f"grid {data['grid']!r}")
        step = parse_step(str(data["step_m"]))
        origin = parse_origin(",".join(str(v) for v in data["origin_m"]))
        if not isinstance(data["settings"], dict) or not isinstance(data["sample"], str):
            raise ValueError("settings / sample")
        want = grid_points(grid, step, origin)
        points = data["points"]
        if not isinstance(points, list) or len(points) != len(want):
            raise ValueError(f"{len(want)} points expected")
        for p, w in zip(points, want, strict=True):
            if not isinstance(p, dict) or any(p.get(k) != w[k] for k in ("point", "ix", "iy")):
                raise ValueError(f"point {w['point']} does not match the grid")
            if p.get("status") not in STATUSES:
                raise ValueError(f"point {w['point']} has status {p.get('status')!r}")
            if not math.isclose(p["x_m"], w["x_m"]) or not math.isclose(p["y_m"], w["y_m"]):
                raise ValueError(f"point {w['point']} is not at its grid position")
    except (KeyError, TypeError, ValueError) as exc:
        raise MapError(
            f"map index {path} is corrupt ({exc}); restore it or start a new map"
        ) from None
    return data


def classify(measured: tuple[float, float], materials: dict[str, tuple[float, float]]) -> str:
    """The material whose (1/J(0), 1/J0) is nearest ``measured`` in log distance."""
    e0, einf = measured
    if not (e0 and einf and e0 > 0 and einf > 0):
        return ""
    return min(
        materials,
        key=lambda n: math.hypot(math.log(e0 / materials[n][0]), math.log(einf / materials[n][1])),
    )


def ascii_summary(index: dict) -> str:
    """One character per point (the class's initial, '.' pending, '!' failed), rows top
    (largest y) to bottom, and a line per done point."""
    nx, ny = index["grid"]
    cells = [["?"] * nx for _ in range(ny)]
    for p in index["points"]:
        mark = {"pending": ".", "failed": "!"}.get(p["status"])
        cells[p["iy"]][p["ix"]] = mark or (p.get("material") or "#")[:1]
    lines = [f"map {index['map_id']} ({nx}x{ny}, step {index['step_m']:g} m):"]
    lines += ["  " + " ".join(row) for row in reversed(cells)]
    for p in index["points"]:
        if p["status"] == "done":
            lines.append(
                f"  {p['point']} ({p['x_m']:+.3g}, {p['y_m']:+.3g}) m: "
                f"1/J(0) {p['instantaneous_modulus_Pa']:.4g} Pa, 1/J0 "
                f"{p['relaxed_modulus_Pa']:.4g} Pa, {p['iterations']} it"
                + (" (warm)" if p["warm_start"] else "")
                + (f", {p['material']}" if p["material"] else "")
            )
        elif p["status"] == "failed":
            lines.append(f"  {p['point']}: failed: {p['error']}")
    return "\n".join(lines)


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
