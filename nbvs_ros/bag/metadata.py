"""``metadata.yaml`` of a rosbag2 (Jazzy, version 9) bag: build, write and read it.

The document is ``rosbag2_bagfile_information`` as ROS 2 Jazzy writes it: block-style YAML in
rosbag2's key order, sequences indented under their key (as yaml-cpp emits them), v9
``offered_qos_profiles`` as a list of QoS dicts (in the MCAP channel metadata the same list is a
YAML *string*, see :func:`dump_yaml`).  PyYAML does both directions.  While a recording is in
progress ``custom_data`` carries the writer's progress keys (:data:`PROGRESS_KEYS`).
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

ROS_DISTRO = "jazzy"
METADATA_VERSION = 9
ROOT_KEY = "rosbag2_bagfile_information"
STATE_KEY = "nbvs.state"
ACCEPTED_KEY = "nbvs.accepted_counts"
UPDATED_KEY = "nbvs.updated_ns"
#: custom_data keys the writer maintains itself (not session information).
PROGRESS_KEYS = (STATE_KEY, ACCEPTED_KEY, UPDATED_KEY)
_INFINITE_NS = 2**63 - 1

# --------------------------------------------------------------------------- QoS


def _duration(value: Any) -> dict[str, int]:
    if isinstance(value, Mapping):
        return {"sec": int(value["sec"]), "nsec": int(value["nsec"])}
    ns = int(getattr(value, "nanoseconds", value))
    ns = min(max(ns, 0), _INFINITE_NS)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _policy(value: Any) -> str:
    if isinstance(value, str):
        return value.lower()
    return str(getattr(value, "name", value)).lower()


def qos_to_dict(qos: Any) -> dict[str, Any]:
    """A rclpy ``QoSProfile`` (or an already rosbag2-style dict) as a rosbag2 v9 QoS dict."""
    if isinstance(qos, Mapping):
        get = qos.__getitem__
    else:

        def get(key: str) -> Any:
            return getattr(qos, key)

    return {
        "history": _policy(get("history")),
        "depth": int(get("depth")),
        "reliability": _policy(get("reliability")),
        "durability": _policy(get("durability")),
        "deadline": _duration(get("deadline")),
        "lifespan": _duration(get("lifespan")),
        "liveliness": _policy(get("liveliness")),
        "liveliness_lease_duration": _duration(get("liveliness_lease_duration")),
        "avoid_ros_namespace_conventions": bool(get("avoid_ros_namespace_conventions")),
    }


# --------------------------------------------------------------------------- YAML


class _Rosbag2Dumper(yaml.SafeDumper):
    """PyYAML's safe dumper, laid out like yaml-cpp (``ros2 bag record``) and quoting safely.

    Block sequences are indented under their mapping key; quoted strings are double-quoted
    (``compression_format: ""`` as rosbag2 has it).  Strings are quoted whenever *any*
    reader could take them for something else: PyYAML resolves YAML 1.1 scalars, but
    ``rosbags`` (ruamel.yaml) reads YAML 1.2, where ``1e3``/``0o17`` are numbers, and YAML 1.1
    itself lists ``y``/``n`` as booleans.
    """

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        super().increase_indent(flow, False)

    def choose_scalar_style(self) -> str:
        style = super().choose_scalar_style()
        return '"' if style == "'" else style

    def ignore_aliases(self, data: Any) -> bool:
        return True  # yaml-cpp writes no anchors; a value shared by two topics is written twice


_Rosbag2Dumper.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
        r"|[-+]?0o[0-7]+|[-+]?0x[0-9a-fA-F]+)$"
    ),
    list("-+.0123456789"),
)
_Rosbag2Dumper.add_implicit_resolver(
    "tag:yaml.org,2002:bool", re.compile(r"^(?:y|Y|n|N)$"), list("yYnN")
)


def dump_yaml(value: Any) -> str:
    """Block-style YAML like yaml-cpp writes (what ``ros2 bag record`` produces).

    Key order is kept, long strings are never wrapped, non-ASCII text is written as UTF-8.
    """
    text: str = yaml.dump(
        value,
        Dumper=_Rosbag2Dumper,
        default_flow_style=False,
        sort_keys=False,
        allow_unicode=True,
        width=float("inf"),
    )
    return text


def load_yaml(text: str) -> Any:
    """A YAML document as plain Python data (``yaml.safe_load``)."""
    return yaml.safe_load(text)


def parse_qos_text(text: str) -> list[dict[str, Any]]:
    """The ``offered_qos_profiles`` channel metadata (a YAML list) as a list of dicts."""
    if not text or not text.strip():
        return []
    try:
        value = load_yaml(text)
    except Exception:  # noqa: BLE001 - foreign writers; QoS is informative only
        return []
    return value if isinstance(value, list) else []


def qos_text(qos: list[dict[str, Any]]) -> str:
    """``offered_qos_profiles`` as the YAML string stored in MCAP channel metadata."""
    return dump_yaml(qos).rstrip("\n") if qos else "[]"


# --------------------------------------------------------------------------- the document


def topic_entry(
    name: str,
    type_name: str,
    qos: list[dict[str, Any]],
    type_hash: str,
    message_count: int,
    serialization_format: str = "cdr",
) -> dict[str, Any]:
    """One item of ``topics_with_message_count``."""
    return {
        "topic_metadata": {
            "name": name,
            "type": type_name,
            "serialization_format": serialization_format,
            "offered_qos_profiles": qos,
            "type_description_hash": type_hash,
        },
        "message_count": message_count,
    }


def bag_info(
    *,
    file_name: str,
    start_ns: int,
    duration_ns: int,
    message_count: int,
    topics: Iterable[dict[str, Any]],
    custom: Mapping[str, str],
) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of a single-file MCAP bag."""
    return {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration_ns},
        "starting_time": {"nanoseconds_since_epoch": start_ns},
        "message_count": message_count,
        "topics_with_message_count": list(topics),
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [file_name],
        "files": [
            {
                "path": file_name,
                "starting_time": {"nanoseconds_since_epoch": start_ns},
                "duration": {"nanoseconds": duration_ns},
                "message_count": message_count,
            }
        ],
        "custom_data": dict(custom),
        "ros_distro": ROS_DISTRO,
    }


class MetadataText:
    """The text :func:`dump_yaml` makes of a ``bag_info`` mapping, each topic entry dumped once.

    A recording rewrites metadata.yaml several times a second and its topic entries are most
    of the text (31 topics: 23 kB, 50 ms of PyYAML per dump, a fifth of the recorder's CPU),
    while of an entry only the message count changes.  An entry is dumped the first time it
    is seen (by its metadata), the count filled in after; the rest of the mapping is dumped
    each time.  The text is the same as ``dump_yaml({ROOT_KEY: info})``; a mapping not shaped
    like :func:`bag_info`'s is dumped whole.
    """

    _TOPICS = "topics_with_message_count"
    _COUNT = "      message_count: "  # the last line of an entry, at its indentation

    def __init__(self) -> None:
        self._entries: dict[str, str] = {}  # repr(topic_metadata) -> entry text up to its count

    def render(self, info: Mapping[str, Any]) -> str:
        keys = list(info)
        topics = info.get(self._TOPICS)
        if not isinstance(topics, list) or not topics or keys[-1] == self._TOPICS:
            return dump_yaml({ROOT_KEY: dict(info)})
        entries = []
        for e in topics:
            text = self._entry(e)
            if text is None:
                return dump_yaml({ROOT_KEY: dict(info)})
            entries.append(text)
        at = keys.index(self._TOPICS)
        head = dump_yaml({ROOT_KEY: {k: info[k] for k in keys[:at]}}) if at else f"{ROOT_KEY}:\n"
        tail = dump_yaml({ROOT_KEY: {k: info[k] for k in keys[at + 1 :]}})
        return "".join([head, f"  {self._TOPICS}:\n", *entries, tail.split("\n", 1)[1]])

    def _entry(self, entry: Any) -> str | None:
        if not isinstance(entry, dict) or list(entry) != ["topic_metadata", "message_count"]:
            return None
        count = entry["message_count"]
        if type(count) is not int:
            return None
        key = repr(entry["topic_metadata"])
        text = self._entries.get(key)
        if text is None:
            doc = {self._TOPICS: [{"topic_metadata": entry["topic_metadata"], "message_count": 0}]}
            body = dump_yaml({ROOT_KEY: doc}).split("\n", 2)[2]
            if not body.endswith(f"{self._COUNT}0\n"):
                return None
            text = self._entries[key] = body[: -len(f"{self._COUNT}0\n")]
        return f"{text}{self._COUNT}{count}\n"


def write_metadata(path: Path, info: Mapping[str, Any], text: MetadataText | None = None) -> None:
    """Atomically (re)write ``path`` (a ``metadata.yaml``) with ``info`` (its text made by
    ``text`` when given: a writer's repeated rewrites)."""
    tmp = path.with_name(".metadata.yaml.tmp")
    body = text.render(info) if text is not None else dump_yaml({ROOT_KEY: dict(info)})
    try:
        tmp.write_text(body, encoding="utf-8")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)  # a full disk must not leave a partial temporary file
        raise


def bag_info_of(doc: Any) -> dict[str, Any] | None:
    """The ``rosbag2_bagfile_information`` mapping of a loaded metadata.yaml, if it has one."""
    info = doc.get(ROOT_KEY) if isinstance(doc, dict) else None
    return info if isinstance(info, dict) else None
