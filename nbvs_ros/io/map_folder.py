"""The inputs of ``nbvs batch``: session bag folders and map folders (``map_index.json``, one
bag per point, as ``nbvs map`` writes it), read into a list of points to analyse.

Only the folder layout and the index are read here (no bag is opened); an unusable index or a
path that is neither a bag nor a map raises :class:`BatchInputError` with one line naming the
file and the fix.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from ..errors import NbvsError
from .map_index import INDEX_NAME

#: The index file of a map folder (written by ``nbvs map``).
MAP_INDEX = INDEX_NAME


class BatchInputError(NbvsError, ValueError):
    """An input of ``nbvs batch`` is unusable; one line naming it and the fix."""


# --------------------------------------------------------------------------- inputs


@dataclass
class BatchItem:
    """One bag to analyse: where it is and which point of which map it is."""

    point: str
    bag: str  # absolute path of the bag folder
    map_id: str = ""
    ix: int | None = None
    iy: int | None = None
    x_m: float = math.nan
    y_m: float = math.nan
    #: "done" (analyse), "not_acquired" (the map's point has no finished bag: not analysed)
    acquisition: str = "done"
    error: str = ""


@dataclass
class MapInfo:
    map_id: str
    folder: str
    nx: int
    ny: int
    step_m: float
    origin_m: tuple[float, float]  # where point (0, 0) is (m)


def _num(v: object) -> float:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


def read_map(folder: Path) -> tuple[MapInfo, list[BatchItem]]:
    """The points of a map folder; BatchInputError when its map_index.json is unusable."""
    index = folder / MAP_INDEX
    fix = "pass a map folder written by `nbvs map` (or repair its map_index.json)"
    try:
        data = json.loads(index.read_text(encoding="utf-8"))
    except OSError as exc:
        raise BatchInputError(f"cannot read {index}: {exc.strerror or exc}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise BatchInputError(f"{index} is not valid JSON ({exc}): {fix}") from None
    if not isinstance(data, dict) or not isinstance(data.get("points"), list):
        raise BatchInputError(f"{index} has no 'points' list: {fix}")
    grid = data.get("grid")
    if (
        not isinstance(grid, list)
        or len(grid) != 2
        or not all(isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in grid)
    ):
        raise BatchInputError(f"{index}: 'grid' must be [nx, ny] of positive integers: {fix}")
    origin = data.get("origin_m") or [0.0, 0.0]
    if not isinstance(origin, list) or len(origin) != 2:
        origin = [0.0, 0.0]
    map_id = str(data.get("map_id") or folder.resolve().name)
    info = MapInfo(
        map_id,
        str(folder),
        grid[0],
        grid[1],
        _num(data.get("step_m")),
        (_num(origin[0]), _num(origin[1])),
    )
    items = []
    for k, p in enumerate(data["points"]):
        if not isinstance(p, dict):
            raise BatchInputError(f"{index}: point {k} is not an object: {fix}")
        point = str(p.get("point") or f"#{k}")
        ix, iy = p.get("ix"), p.get("iy")
        bag = p.get("bag")
        item = BatchItem(
            point=point,
            bag="",
            map_id=map_id,
            ix=ix if isinstance(ix, int) and not isinstance(ix, bool) else None,
            iy=iy if isinstance(iy, int) and not isinstance(iy, bool) else None,
            x_m=_num(p.get("x_m")),
            y_m=_num(p.get("y_m")),
        )
        status = p.get("status", "done")
        if isinstance(bag, str) and bag:
            path = Path(bag)
            item.bag = str((path if path.is_absolute() else folder / path).resolve())
        if status != "done":
            item.acquisition = "not_acquired"
            item.error = f"acquisition {status}" + (f": {p['error']}" if p.get("error") else "")
        elif not item.bag:
            item.acquisition = "failed"
            item.error = f"{index}: point {point} names no bag"
        items.append(item)
    # The map grid's origin_m is its centre (`nbvs map --origin`); the images need the
    # first point's place: point (0, 0) itself when the index has it.
    first = next((i for i in items if (i.ix, i.iy) == (0, 0) and math.isfinite(i.x_m)), None)
    if first is not None and math.isfinite(first.y_m):
        info.origin_m = (first.x_m, first.y_m)
    return info, items


def discover(paths: list[str]) -> tuple[list[BatchItem], list[MapInfo]]:
    """The bags of the arguments, in order; BatchInputError for a path that is neither."""
    items: list[BatchItem] = []
    maps: list[MapInfo] = []
    for arg in paths:
        path = Path(arg)
        if (path / MAP_INDEX).is_file():
            info, pts = read_map(path)
            if any(m.map_id == info.map_id for m in maps):
                raise BatchInputError(f"map {info.map_id!r} is given twice ({arg}): pass it once")
            maps.append(info)
            items += pts
        elif (path / "metadata.yaml").is_file() or (path.is_dir() and any(path.glob("*.mcap"))):
            items.append(BatchItem(point=path.resolve().name, bag=str(path.resolve())))
        elif not path.exists():
            raise BatchInputError(f"{arg} does not exist: pass bag or map folders")
        else:
            raise BatchInputError(
                f"{arg} is neither a session bag (no metadata.yaml) nor a map folder (no "
                f"{MAP_INDEX}): pass bag folders or map folders"
            )
    if not items:
        raise BatchInputError("the maps hold no points: nothing to analyse")
    return items, maps
