"""Channels of a damaged bag: schemas and channels for messages whose Channel record was lost,
inferred from this project's own metadata.yaml."""

from __future__ import annotations

from typing import Any

from mcap.records import Channel, Schema

from .errors import BagError
from .mcap_scan import ScanState
from .metadata import STATE_KEY, parse_qos_text, qos_text
from .schema import message_definition


def infer_channels(
    st: ScanState, metadata: dict[str, Any] | None, custom_data: dict[str, str]
) -> tuple[dict[int, Schema], dict[int, Channel]] | None:
    """Schemas and channels for messages whose Channel record was in a damaged chunk.

    Only for bags of this project's writer (``nbvs.state`` in metadata.yaml): it registers
    channel ``k`` for the ``k``-th topic of metadata.yaml.  Every channel that *was* read
    must agree with that order, else nothing is inferred.  The schema is a readable one of
    the same type, or the installed definition; a type with neither stays unreadable.
    """
    if STATE_KEY not in custom_data or metadata is None:
        return None
    if st.header is not None and not st.header.library.startswith("nbvs_ros"):
        return None
    entries = [
        (e or {}).get("topic_metadata") or {}
        for e in metadata.get("topics_with_message_count") or []
    ]
    for cid, chan in st.channels.items():
        if not 1 <= cid <= len(entries) or entries[cid - 1].get("name") != chan.topic:
            return None
    by_type = {sch.name: sch for sch in st.schemas.values()}
    next_schema = max(st.schemas, default=0) + 1
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    for cid in sorted(st.orphans):
        if not 1 <= cid <= len(entries) or not entries[cid - 1].get("name"):
            return None
        tm = entries[cid - 1]
        typ = str(tm.get("type", ""))
        schema = by_type.get(typ)
        if schema is None:
            try:
                text = message_definition(typ)
            except BagError:
                continue
            schema = Schema(id=next_schema, name=typ, encoding="ros2msg", data=text.encode("utf-8"))
            next_schema += 1
            by_type[typ] = schema
        schemas[schema.id] = schema
        qos = tm.get("offered_qos_profiles")
        qos_list = parse_qos_text(qos) if isinstance(qos, str) else qos or []
        channels[cid] = Channel(
            id=cid,
            topic=str(tm["name"]),
            message_encoding=str(tm.get("serialization_format", "cdr")),
            schema_id=schema.id,
            metadata={
                "offered_qos_profiles": qos_text(qos_list),
                "topic_type_hash": str(tm.get("type_description_hash", "")),
            },
        )
    return (schemas, channels) if channels else None
