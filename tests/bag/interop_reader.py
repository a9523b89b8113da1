"""Read a bag with rosbags only (no nbvs_ros, no rclpy) and print counts as JSON.

Run as ``python -I tests/bag/interop_reader.py BAG_DIR``.  An import hook refuses rclpy, the
project and the compiled interfaces, so this proves the bag is self-describing: rosbags decodes
every message from the definitions embedded in the MCAP schemas (Stores.ROS2_JAZZY typestore).
"""

import importlib.abc
import json
import sys
from pathlib import Path

FORBIDDEN = ("rclpy", "nbvs_ros", "nbvs_msgs", "std_msgs", "builtin_interfaces", "rosidl")


class _Refuse(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0].startswith(FORBIDDEN):
            raise ImportError(f"interop reader must not import {name}")
        return None


sys.meta_path.insert(0, _Refuse())

from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402


def main(bag: str) -> None:
    counts: dict[str, int] = {}
    decoded: dict[str, int] = {}
    samples: dict[str, int] = {}
    sums: dict[str, float] = {}
    runs: dict[str, int] = {}
    strings: list[str] = []
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn in reader.connections:
            counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
        types = {c.topic: c.msgtype for c in reader.connections}
        hashes = {c.topic: c.digest for c in reader.connections}
        for conn, _t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            decoded[conn.topic] = decoded.get(conn.topic, 0) + 1
            if conn.msgtype == "nbvs_msgs/msg/SignalBlock":
                samples[conn.topic] = samples.get(conn.topic, 0) + len(msg.data)
                sums[conn.topic] = sums.get(conn.topic, 0.0) + float(msg.data.sum())
                runs[msg.run_id] = runs.get(msg.run_id, 0) + len(msg.data)
            elif conn.msgtype == "std_msgs/msg/String":
                strings.append(msg.data)
            elif conn.msgtype == "nbvs_msgs/msg/Waveform":
                samples[conn.topic] = samples.get(conn.topic, 0) + len(msg.samples)
    json.dump(
        {
            "counts": counts,
            "decoded": decoded,
            "samples": samples,
            "sums": sums,
            "runs": runs,
            "strings": strings,
            "types": types,
            "hashes": hashes,
            "forbidden_loaded": sorted(m for m in sys.modules if m.startswith(FORBIDDEN)),
        },
        sys.stdout,
    )


if __name__ == "__main__":
    main(sys.argv[1])
