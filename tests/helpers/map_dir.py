"""A synthetic map folder (``map_index.json`` + one session bag per point), as ``nbvs map``
writes it, and plain bags with a recorded stage position."""

from __future__ import annotations

import json
from pathlib import Path

from tests.helpers.session_bag import write_session_bag


def stage_position(x_m: float, y_m: float, surface: str = "soft"):
    """An ``extra`` for write_session_bag: one /nbvs/stage/position message at (x, y)."""

    def extra(w, put) -> None:
        from geometry_msgs.msg import PointStamped

        from nbvs_ros.graph import LATCHED_QOS, Topics

        w.add_topic(
            Topics.STAGE_POSITION, "geometry_msgs/msg/PointStamped", [LATCHED_QOS.profile()]
        )
        msg = PointStamped()
        msg.header.frame_id = surface
        msg.point.x, msg.point.y = x_m, y_m
        put(Topics.STAGE_POSITION, msg)

    return extra


def write_map(
    folder: Path,
    map_id: str = "m1",
    nx: int = 2,
    ny: int = 2,
    step_m: float = 1e-6,
    *,
    broken: tuple[str, ...] = (),
    statuses: dict[str, str] | None = None,
    absolute: bool = False,
) -> Path:
    """A map folder of nx x ny analysable bags (each a slightly different record).

    ``broken``: point ids whose bag folder holds a metadata.yaml and nothing else (it cannot be
    analysed); ``statuses``: point id -> map status other than 'done' (no bag written).
    """
    folder.mkdir(parents=True, exist_ok=True)
    statuses = statuses or {}
    points = []
    k = 0
    for iy in range(ny):
        for ix in range(nx):
            pid = f"p{k:03d}"
            bag = folder / pid
            status = statuses.get(pid, "done")
            if pid in broken:
                bag.mkdir()
                (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
            elif status == "done":
                write_session_bag(
                    bag, f"s20270101T00000{k % 10}-{map_id}-{pid}", duration_s=0.4 + 0.05 * k
                )
            points.append(
                {
                    "point": pid,
                    "ix": ix,
                    "iy": iy,
                    "x_m": ix * step_m,
                    "y_m": iy * step_m,
                    "bag": str(bag.resolve()) if absolute else pid,
                    "status": status,
                    "error": "stage fault" if status == "failed" else None,
                    "iterations": 3,
                    "warm_start": k > 0,
                }
            )
            k += 1
    index = {
        "map_id": map_id,
        "grid": [nx, ny],
        "step_m": step_m,
        "origin_m": [0.0, 0.0],
        "points": points,
    }
    (folder / "map_index.json").write_text(json.dumps(index, indent=2))
    return folder
