"""Damage-tolerant reading of one MCAP file: probe its start and end, stream its records.

``scan_records`` walks the records of a file without needing its footer or summary (an
interrupted recording).  It frames every record itself (opcode, length, body within the file)
and validates each chunk's CRC.  A chunk whose CRC fails is skipped; a damaged record frame (a
length running past the end of the file or into garbage) makes it *resynchronise*: it searches
forward from the end of the last good chunk for the next plausible Chunk record (opcode 0x06,
a consistent header, a known compression, the uncompressed size and CRC verifying) and
continues there, so only the damaged chunks are lost.  A record cut off by the end of the file
with no chunk after it is a truncation (an interrupted recording).  :class:`ScanState` notes
how far the scan got, what it skipped and why it stopped.
"""

from __future__ import annotations

import mmap
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

from mcap.data_stream import ReadDataStream
from mcap.records import Channel, Chunk, Footer, Header, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import MAGIC_SIZE, breakup_chunk

MCAP_MAGIC = b"\x89MCAP0\r\n"
#: Largest single record the scanner believes (a damaged length field must not exhaust memory).
RECORD_LIMIT = 1 << 31
_FRAME = 9  # opcode (1) + length (8)
_CHUNK_FIXED = 8 + 8 + 8 + 4 + 4 + 8  # start, end, uncompressed size, crc, compression, data len
_COMPRESSIONS = ("", "zstd", "lz4")
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 2, 3, 4, 5, 6
_OP_METADATA = 0x0C
_OP_LAST_KNOWN = 0x0F  # DataEnd; 0x10-0x7F are unassigned, 0x80-0xFF private (skipped)


@dataclass
class ScanState:
    """What a scan found so far, and where and why it stopped."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    orphans: dict[int, int] = field(default_factory=dict)  # messages of channels never seen
    metadata: list[Metadata] = field(default_factory=list)
    chunks: int = 0
    bad_chunks: int = 0  # chunks failing their CRC + damaged regions skipped by resync
    damage: list[str] = field(default_factory=list)  # one phrase per skipped chunk or region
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


def _chunk_at(buf: mmap.mmap, pos: int) -> tuple[Chunk, int] | None:
    """The Chunk record framed at ``pos`` and its end, if its frame is self-consistent."""
    size = len(buf)
    if pos + _FRAME + _CHUNK_FIXED > size or buf[pos] != _OP_CHUNK:
        return None
    (length,) = struct.unpack_from("<Q", buf, pos + 1)
    end = pos + _FRAME + length
    if length < _CHUNK_FIXED or length > RECORD_LIMIT or end > size:
        return None
    body = pos + _FRAME
    start_ns, end_ns, usize, crc, clen = struct.unpack_from("<QQQII", buf, body)
    if clen > 16 or start_ns > end_ns:
        return None
    try:
        compression = bytes(buf[body + 32 : body + 32 + clen]).decode("ascii")
    except UnicodeDecodeError:
        return None
    if compression not in _COMPRESSIONS:
        return None
    data_at = body + 32 + clen + 8
    if data_at > end:
        return None
    (dlen,) = struct.unpack_from("<Q", buf, body + 32 + clen)
    if data_at + dlen != end or (compression == "" and dlen != usize):
        return None
    chunk = Chunk(
        compression=compression,
        data=bytes(buf[data_at:end]),
        message_end_time=end_ns,
        message_start_time=start_ns,
        uncompressed_crc=crc,
        uncompressed_size=usize,
    )
    return chunk, end


def _open_chunk(chunk: Chunk) -> list[McapRecord] | None:
    """The records of ``chunk`` if its CRC (or, without one, its inner framing) checks."""
    try:
        records = breakup_chunk(chunk, validate_crc=True)
    except Exception:  # noqa: BLE001 - CRC mismatch, bad compression, broken inner records
        return None
    if chunk.uncompressed_crc == 0 and not records:
        return None
    return records


def _resync(buf: mmap.mmap, start: int) -> tuple[int, Chunk, int, list[McapRecord]] | None:
    """The first plausible, verifying Chunk record at or after ``start``."""
    q = buf.find(bytes([_OP_CHUNK]), start)
    while q >= 0:
        framed = _chunk_at(buf, q)
        if framed is not None:
            records = _open_chunk(framed[0])
            if records is not None:
                return q, framed[0], framed[1], records
        q = buf.find(bytes([_OP_CHUNK]), q + 1)
    return None


def _read_body(buf: mmap.mmap, op: int, body: int, end: int) -> McapRecord | None:
    """A top-level non-chunk record the scan uses (others are skipped by their length)."""
    stream = ReadDataStream(BytesIO(buf[body:end]))
    if op == _OP_HEADER:
        return Header.read(stream)
    if op == _OP_FOOTER:
        return Footer.read(stream)
    if op == _OP_SCHEMA:
        return Schema.read(stream)
    if op == _OP_CHANNEL:
        return Channel.read(stream)
    if op == _OP_MESSAGE:
        return Message.read(stream, end - body)
    if op == _OP_METADATA:
        return Metadata.read(stream)
    return None


def scan_records(
    path: Path, st: ScanState, topics: set[str] | None, want_messages: bool
) -> Iterator[tuple[Channel, Message]]:
    """Stream the messages of ``path``, skipping damage (see the module docstring).

    ``st`` may come pre-filled with schemas and channels (from the file's summary), so the
    messages of a channel whose defining chunk is damaged are still read.
    """
    with path.open("rb") as f:
        if path.stat().st_size < MAGIC_SIZE:
            st.stop = "ends inside the magic bytes (truncated)"
            return
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
            yield from _walk(buf, st, topics, want_messages)


def _walk(
    buf: mmap.mmap, st: ScanState, topics: set[str] | None, want_messages: bool
) -> Iterator[tuple[Channel, Message]]:
    size = len(buf)
    if buf[:MAGIC_SIZE] != MCAP_MAGIC:
        st.stop = "is not an MCAP file (bad magic bytes)"
        return
    pos = MAGIC_SIZE
    resume = pos  # a resync searches from here: the end of the last good chunk
    st.readable_bytes = pos
    while True:
        if pos >= size:
            st.stop = "ends without a footer"
            return
        inner: list[McapRecord] | None = None
        problem = ""
        end = size + 1
        if size - pos < _FRAME:
            problem = "truncated"
        else:
            op = buf[pos]
            (length,) = struct.unpack_from("<Q", buf, pos + 1)
            end = pos + _FRAME + length
            if op == 0 or _OP_LAST_KNOWN < op < 0x80:
                problem = f"unknown record opcode 0x{op:02x}"
            elif end > size:
                problem = (
                    "truncated"
                    if length <= RECORD_LIMIT
                    else f"record length {length} out of range"
                )
            elif op == _OP_CHUNK:
                framed = _chunk_at(buf, pos)
                if framed is None:
                    problem = "inconsistent chunk header"
                else:
                    inner = _open_chunk(framed[0])
                    if inner is None:
                        st.bad_chunks += 1
                        st.damage.append(f"chunk at byte {pos} failed its CRC check")
                        pos = resume = st.readable_bytes = end
                        continue
                    st.chunks += 1
                    resume = end
            else:
                try:
                    record = _read_body(buf, op, pos + _FRAME, end)
                except Exception:  # noqa: BLE001 - a body that does not fit its frame
                    problem = f"unreadable record (opcode 0x{op:02x})"
                else:
                    if isinstance(record, Header):
                        st.header = record
                    elif isinstance(record, Footer):
                        st.footer = True
                        st.readable_bytes = end
                        return
                    elif isinstance(record, Metadata):
                        st.metadata.append(record)
                    elif record is not None:
                        inner = [record]
        if problem:
            found = _resync(buf, resume)
            if found is None:
                st.stop = (
                    "ends inside a record (truncated)"
                    if problem == "truncated"
                    else f"is unreadable after byte {pos} ({problem})"
                )
                return
            q, _chunk, end, inner = found
            st.bad_chunks += 1
            why = "length runs past the end of the file" if problem == "truncated" else problem
            st.damage.append(f"record at byte {pos} unreadable ({why}); resumed at byte {q}")
            pos = q
            st.chunks += 1
            resume = end
        st.readable_bytes = end
        pos = end
        for rec in inner or ():
            if isinstance(rec, Schema):
                st.schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                st.channels[rec.id] = rec
            elif isinstance(rec, Message):
                chan = st.channels.get(rec.channel_id)
                if chan is None:
                    st.orphans[rec.channel_id] = st.orphans.get(rec.channel_id, 0) + 1
                    continue
                st.counts[rec.channel_id] = st.counts.get(rec.channel_id, 0) + 1
                if st.start_ns is None or rec.log_time < st.start_ns:
                    st.start_ns = rec.log_time
                st.end_ns = max(st.end_ns, rec.log_time)
                if want_messages and (topics is None or chan.topic in topics):
                    yield chan, rec
