"""Damage-tolerant reading of one MCAP file: probe its start and end, stream its records.

``scan_records`` walks the records of a file without needing its footer or summary (an
interrupted recording), validates each chunk's CRC and stops quietly at the first damage,
noting in a :class:`ScanState` how far it got and why it stopped.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import MAGIC_SIZE, StreamReader, breakup_chunk

MCAP_MAGIC = b"\x89MCAP0\r\n"
#: Largest single record the scanner believes (a damaged length field must not exhaust memory).
RECORD_LIMIT = 1 << 31


@dataclass
class ScanState:
    """What a scan found so far, and where and why it stopped."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    chunks: int = 0
    bad_chunks: int = 0
    readable_bytes: int = 0
    start_ns: int | None = None
    end_ns: int = 0
    footer: bool = False
    stop: str = ""  # why the scan stopped before a footer
    header: Header | None = None


def probe(path: Path) -> str:
    """'' if the file starts like an MCAP file, else the problem."""
    try:
        size = path.stat().st_size
        with path.open("rb") as f:
            head = f.read(MAGIC_SIZE)
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    if size == 0:
        return "is empty (the recorder stopped before writing anything)"
    if head != MCAP_MAGIC[: len(head)] or len(head) < MAGIC_SIZE:
        return "is not an MCAP file (bad magic bytes)"
    return ""


def has_footer(path: Path) -> bool:
    size = path.stat().st_size
    if size < 2 * MAGIC_SIZE + 29:
        return False
    with path.open("rb") as f:
        f.seek(size - MAGIC_SIZE)
        return f.read(MAGIC_SIZE) == MCAP_MAGIC


def scan_records(
    path: Path, st: ScanState, topics: set[str] | None, want_messages: bool
) -> Iterator[tuple[Channel, Message]]:
    """Stream the records of ``path``; stop quietly (``st.stop``) at the first damage."""
    with path.open("rb") as f:
        reader = StreamReader(f, emit_chunks=True, record_size_limit=RECORD_LIMIT)
        records = reader.records
        while True:
            try:
                record = next(records)
            except StopIteration:
                if not st.footer:
                    st.stop = "ends without a footer"
                return
            except Exception as exc:  # noqa: BLE001 - any parse failure means damage here
                name = type(exc).__name__
                st.stop = (
                    "ends inside a record (truncated)"
                    if name == "EndOfFile"
                    else f"is unreadable after byte {st.readable_bytes} ({name})"
                )
                return
            st.readable_bytes = f.tell()
            if isinstance(record, Header):
                st.header = record
                continue
            if isinstance(record, Footer):
                st.footer = True
                continue
            if isinstance(record, Metadata):
                st.metadata.append(record)
                continue
            if isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception:  # noqa: BLE001 - CRC mismatch or a broken chunk body
                    st.bad_chunks += 1
                    continue
                st.chunks += 1
            else:
                inner = [record]
            for rec in inner:
                if isinstance(rec, Schema):
                    st.schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    st.channels[rec.id] = rec
                elif isinstance(rec, Message):
                    chan = st.channels.get(rec.channel_id)
                    if chan is None:
                        continue
                    st.counts[rec.channel_id] = st.counts.get(rec.channel_id, 0) + 1
                    if st.start_ns is None or rec.log_time < st.start_ns:
                        st.start_ns = rec.log_time
                    st.end_ns = max(st.end_ns, rec.log_time)
                    if want_messages and (topics is None or chan.topic in topics):
                        yield chan, rec
