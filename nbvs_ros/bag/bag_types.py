"""What a bag reader returns: one raw message, one topic's summary, one MCAP file's state; and
the check of a metadata.yaml's shape."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from mcap.records import Channel, Schema


class RawMessage(NamedTuple):
    """One serialized message as stored."""

    topic: str
    type: str
    log_time_ns: int
    data: bytes
    publish_time_ns: int
    sequence: int


@dataclass
class TopicInfo:
    """A topic of the bag (from the MCAP channel, completed from metadata.yaml)."""

    name: str
    type: str
    count: int = 0
    serialization_format: str = "cdr"
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_hash: str = ""
    definition: str = ""
    channel_metadata: dict[str, str] = field(default_factory=dict)
    in_file: bool = True  # False: declared in metadata.yaml only


@dataclass
class FileInfo:
    """One MCAP file of the bag and how it could be read."""

    path: Path
    size: int
    complete: bool  # valid footer and summary
    problem: str = ""  # why not complete
    message_count: int = 0
    chunks: int = 0
    bad_chunks: int = 0
    readable_bytes: int = 0  # bytes up to the end of the last good record
    start_ns: int = 0
    end_ns: int = 0
    library: str = ""
    profile: str = ""
    summary: bool = False  # a valid footer and summary were read
    verified: bool = False  # every chunk was read and CRC-checked
    damage: list[str] = field(default_factory=list)  # what a full read skipped
    expected_counts: dict[str, int] | None = None  # per topic, from the summary
    _schemas: dict[int, Schema] = field(default_factory=dict, repr=False)
    _channels: dict[int, Channel] = field(default_factory=dict, repr=False)


def metadata_problem(info: dict[str, Any]) -> str | None:
    """Why the fields this reader uses have the wrong types (None if they are usable)."""

    def kind(x: Any) -> str:
        return type(x).__name__

    storage = info.get("storage_identifier")
    if storage is not None and not isinstance(storage, str):
        return f"storage_identifier is a {kind(storage)}, not a string"
    rel = info.get("relative_file_paths")
    if rel is not None and not (isinstance(rel, list) and all(isinstance(r, str) for r in rel)):
        return f"relative_file_paths is a {kind(rel)}, not a list of file names"
    topics = info.get("topics_with_message_count")
    if topics is None:
        return None
    if not isinstance(topics, list):
        return f"topics_with_message_count is a {kind(topics)}, not a list"
    for i, entry in enumerate(topics):
        tm = entry.get("topic_metadata") if isinstance(entry, dict) else entry
        if not isinstance(tm, dict):
            return f"topics_with_message_count[{i}] has no topic_metadata mapping"
        name, qos = tm.get("name"), tm.get("offered_qos_profiles")
        if name is not None and not isinstance(name, str):
            return f"topics_with_message_count[{i}].topic_metadata.name is a {kind(name)}"
        if qos is not None and not isinstance(qos, str | list):
            return f"topics_with_message_count[{i}] offered_qos_profiles is a {kind(qos)}"
    return None
