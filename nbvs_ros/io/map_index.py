"""The index of a viscoelastic map (``nbvs map``): its grid, its points and their status.

A map folder holds ``map_index.json``: what the map is (id, grid, step, origin, sample, the
settings every session ran with) and, per point in visiting order (serpentine rows), where
it is, its bag, ``pending | done | failed``, its moduli and its class.  The index is written
atomically and checked on every load, so ``nbvs map --resume`` and ``nbvs batch`` trust it.
ROS-free.
"""

from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path

from ..errors import NbvsError
from ..ids import InvalidIdError, check_id

#: Every map point lies within this distance (m) of the stage origin in x and y: the soft
#: sample's neighbourhood (the simulated hard reference starts at x = 2.5 mm).
MAP_TRAVEL_M = 2.0e-3
#: Longest map id (the session id is ``<map id>.p<k>``, plus the learner's run suffixes).
MAX_MAP_ID_LEN = 64
#: Largest grid side.
MAX_GRID = 100
#: The index file of a map folder.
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
