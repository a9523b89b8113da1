"""Write one rosbag2 (Jazzy, metadata version 9) bag directory with a single MCAP file.

Layout: ``<bag_dir>/<name>_0.mcap`` (profile ``ros2``, schemas ``ros2msg``, messages ``cdr``,
channel metadata ``offered_qos_profiles`` + ``topic_type_hash``) and ``<bag_dir>/metadata.yaml``.

Crash safety: the MCAP is written through an unbuffered file descriptor, so every finished
chunk is in the kernel as soon as it is complete (a SIGKILL loses only the chunk in progress).
Chunks end at ``chunk_size_bytes`` or ``flush_interval_s`` after their first message, whichever
comes first.  ``metadata.yaml`` is written on open and rewritten on every new topic, every
finished chunk and at most every ``progress_interval_s`` while writing; until ``close`` its
``custom_data`` says ``nbvs.state: recording`` and carries the number of messages accepted so
far per topic (``nbvs.accepted_counts``).  Between metadata updates the same counts go to a
small sidecar ``<file>.progress`` (overwritten in place with one ``pwrite`` per message, a few
microseconds), so ``recover`` can count the messages lost in the unfinished chunk; ``close``
removes the sidecar.

Live-writer signal: while the writer is open it holds an exclusive ``flock`` on the ``.mcap``
file (:mod:`nbvs_ros.bag.lock`); ``recover`` refuses a bag whose file is locked.  The kernel
releases the lock when the process dies, so a crashed recording is recoverable at once.
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import threading
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType, Writer

import nbvs_ros

from .errors import BagError
from .lock import lock_writer
from .metadata import (
    ACCEPTED_KEY,
    PROGRESS_KEYS,
    STATE_KEY,
    UPDATED_KEY,
    MetadataText,
    bag_info,
    dump_yaml,
    qos_text,
    qos_to_dict,
    topic_entry,
    write_metadata,
)
from .schema import full_type_name, message_definition, type_hash

DEFAULT_CHUNK_SIZE = 2 * 1024 * 1024
PROGRESS_SUFFIX = ".progress"
_COMPRESSION = {
    None: CompressionType.NONE,
    "": CompressionType.NONE,
    "none": CompressionType.NONE,
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
}


def _mcap_library() -> str:
    try:
        mcap_version = importlib.metadata.version("mcap")
    except Exception:  # noqa: BLE001 - a version string is cosmetic
        mcap_version = "unknown"
    return f"nbvs_ros {nbvs_ros.__version__} (python mcap {mcap_version})"


class _FdSink:
    """Unbuffered, position-tracking file sink for ``mcap.Writer`` (no user-space buffer)."""

    def __init__(self, path: Path) -> None:
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        lock_writer(self.fd)  # a new file: nobody else can hold it
        self.pos = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        n = len(view)
        while view:
            written = os.write(self.fd, view)
            view = view[written:]
        self.pos += n
        return n

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        pass

    def fsync(self) -> None:
        os.fsync(self.fd)

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


# --------------------------------------------------------------------------- writer


@dataclass
class _Topic:
    name: str
    type: str
    qos: list[dict[str, Any]]
    type_hash: str
    channel_id: int
    accepted: int = 0
    on_disk: int = 0


class BagWriter:
    """Writes one rosbag2 bag directory (see the module docstring); thread-safe.

    ``bag_dir`` must not exist or be empty (``exist_ok=True`` only requires that the MCAP file
    itself does not exist; ``recover`` uses it).  ``compression`` is ``None``, ``"zstd"`` or
    ``"lz4"`` (MCAP chunk compression; metadata keeps ``compression_format: ''`` as rosbag2's
    MCAP plugin does).
    """

    def __init__(
        self,
        bag_dir: str | Path,
        *,
        chunk_size_bytes: int = DEFAULT_CHUNK_SIZE,
        compression: str | None = None,
        flush_interval_s: float = 1.0,
        progress_interval_s: float = 0.25,
        file_name: str | None = None,
        exist_ok: bool = False,
        fsync: bool = False,
        progress_file: bool = True,
    ) -> None:
        self.path = Path(bag_dir)
        if compression not in _COMPRESSION:
            raise BagError(
                self.path, f"unknown compression {compression!r}", "use None, 'zstd' or 'lz4'"
            )
        if self.path.exists() and not self.path.is_dir():
            raise BagError(self.path, "exists and is not a directory", "choose a new bag path")
        if self.path.is_dir() and any(self.path.iterdir()) and not exist_ok:
            raise BagError(
                self.path,
                "bag directory already exists and is not empty",
                "choose a new bag path (bags are never overwritten)",
            )
        self.path.mkdir(parents=True, exist_ok=True)
        self.file_name = file_name or f"{self.path.name}_0.mcap"
        self.file_path = self.path / self.file_name
        self.metadata_path = self.path / "metadata.yaml"
        try:
            self._sink = _FdSink(self.file_path)
        except FileExistsError:
            raise BagError(
                self.file_path,
                "already exists",
                "choose a new bag path (bags are never overwritten)",
            ) from None
        # mcap annotates the stream as IO[Any] but only calls write/tell/flush/close; _FdSink
        # deliberately is no RawIOBase (mcap would wrap that in a user-space BufferedWriter).
        self._writer = Writer(
            self._sink,  # type: ignore[arg-type]
            chunk_size=int(chunk_size_bytes),
            compression=_COMPRESSION[compression],
        )
        self._writer.start(profile="ros2", library=_mcap_library())
        self._lock = threading.RLock()
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self._custom: dict[str, str] = {}
        self._metadata_text = MetadataText()  # its topic entries dumped once, not per rewrite
        self._start_ns: int | None = None
        self._end_ns = 0
        self._flush_interval = float(flush_interval_s)
        self._progress_interval = float(progress_interval_s)
        self._chunk_opened = 0.0  # monotonic time of the first message of the open chunk
        self._last_progress = 0.0
        self._unflushed = 0
        self._fsync = fsync
        self._closed = False
        self.progress_path = self.path / f"{self.file_name}{PROGRESS_SUFFIX}"
        self._progress_fd = -1
        self._progress_len = 0
        if progress_file:
            self._progress_fd = os.open(
                self.progress_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644
            )
        self._write_metadata(final=False)

    # -- API ---------------------------------------------------------------------------

    def add_topic(
        self,
        name: str,
        type_name: str,
        qos_profiles: Iterable[Any] | None = None,
        *,
        definition: str | None = None,
        type_description_hash: str | None = None,
        metadata: Mapping[str, str] | None = None,
    ) -> None:
        """Declare a topic (once); schema text and hash come from the installed interfaces.

        ``definition``/``type_description_hash``/``metadata`` override what is looked up and
        generated (used to copy channels verbatim from another bag).
        """
        with self._lock:
            self._check_open()
            full = full_type_name(type_name)
            if name in self._topics:
                if self._topics[name].type != full:
                    raise BagError(
                        self.path,
                        f"topic {name} already added as {self._topics[name].type}, not {full}",
                    )
                return
            qos = [qos_to_dict(q) for q in (qos_profiles or [])]
            thash = type_description_hash if type_description_hash is not None else type_hash(full)
            if full not in self._schemas:
                text = definition if definition is not None else message_definition(full)
                self._schemas[full] = self._writer.register_schema(
                    name=full, encoding="ros2msg", data=text.encode("utf-8")
                )
            chan_meta = (
                dict(metadata)
                if metadata is not None
                else {
                    "offered_qos_profiles": qos_text(qos),
                    "topic_type_hash": thash,
                }
            )
            cid = self._writer.register_channel(
                topic=name,
                message_encoding="cdr",
                schema_id=self._schemas[full],
                metadata=chan_meta,
            )
            self._topics[name] = _Topic(name, full, qos, thash, cid)
            self._write_metadata(final=False)

    def write(
        self,
        topic: str,
        serialized: bytes | bytearray | memoryview,
        log_time_ns: int,
        publish_time_ns: int | None = None,
        sequence: int = 0,
    ) -> None:
        """Append one serialized (CDR) message of a declared topic."""
        with self._lock:
            self._check_open()
            t = self._topics.get(topic)
            if t is None:
                raise BagError(
                    self.path,
                    f"topic {topic} was not added",
                    "call add_topic(name, type) before writing",
                )
            log_time_ns = int(log_time_ns)
            before = self._sink.pos
            now = time.monotonic()
            if self._unflushed == 0:
                self._chunk_opened = now
            # mcap annotates data as bytes but only copies it into its BytesIO (any buffer)
            self._writer.add_message(
                channel_id=t.channel_id,
                log_time=log_time_ns,
                data=serialized,  # type: ignore[arg-type]
                publish_time=log_time_ns if publish_time_ns is None else int(publish_time_ns),
                sequence=int(sequence) & 0xFFFFFFFF,
            )
            t.accepted += 1
            self._unflushed += 1
            if self._start_ns is None or log_time_ns < self._start_ns:
                self._start_ns = log_time_ns
            self._end_ns = max(self._end_ns, log_time_ns)
            if self._progress_fd >= 0:
                self._write_progress()
            if self._sink.pos != before:
                self._chunk_done()
            elif now - self._chunk_opened >= self._flush_interval:
                self._flush_locked()
            elif now - self._last_progress >= self._progress_interval:
                self._write_metadata(final=False)

    def flush(self) -> None:
        """End the chunk in progress now (makes everything written so far crash-safe)."""
        with self._lock:
            self._check_open()
            self._flush_locked()

    def maybe_flush(self) -> None:
        """Flush if the open chunk is older than ``flush_interval_s`` (call from a timer)."""
        with self._lock:
            if (
                not self._closed
                and self._pending()
                and time.monotonic() - self._chunk_opened >= self._flush_interval
            ):
                self._flush_locked()

    def set_custom_data(self, key: str, value: str) -> None:
        """Session information stored in metadata.yaml ``custom_data`` (strings only)."""
        if not isinstance(key, str) or not isinstance(value, str):
            raise BagError(self.path, f"custom_data {key!r}: {value!r} must map str to str")
        if key in PROGRESS_KEYS:
            raise BagError(self.path, f"custom_data key {key} is reserved for the writer")
        with self._lock:
            self._check_open()
            self._custom[key] = value
            self._write_metadata(final=False)

    @property
    def counts(self) -> dict[str, int]:
        """Messages accepted per topic."""
        with self._lock:
            return {t.name: t.accepted for t in self._topics.values()}

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Finish the MCAP (summary, footer) and write the final metadata.yaml."""
        with self._lock:
            if self._closed:
                return
            try:
                self._writer.add_metadata(
                    "rosbag2", {"serialized_metadata": dump_yaml(self._bag_info(final=True))}
                )
                self._writer.finish()
                for t in self._topics.values():
                    t.on_disk = t.accepted
                if self._fsync:
                    self._sink.fsync()
            finally:
                self._sink.close()
                self._closed = True
            self._write_metadata(final=True)
            if self._progress_fd >= 0:
                os.close(self._progress_fd)
                self._progress_fd = -1
                self.progress_path.unlink(missing_ok=True)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- internals -----------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(self.file_path, "bag writer is closed")

    def _pending(self) -> bool:
        return self._unflushed > 0

    def _flush_locked(self) -> None:
        if not self._pending():
            return
        self._writer.flush()
        self._chunk_done()

    def _chunk_done(self) -> None:
        self._unflushed = 0
        for t in self._topics.values():
            t.on_disk = t.accepted
        if self._fsync:
            self._sink.fsync()
        self._write_metadata(final=False)

    def _write_progress(self) -> None:
        data = json.dumps(
            {t.name: t.accepted for t in self._topics.values()}, separators=(",", ":")
        ).encode()
        n = len(data)
        if n < self._progress_len:
            data += b" " * (self._progress_len - n)
        self._progress_len = max(self._progress_len, n)
        os.pwrite(self._progress_fd, data, 0)

    def _bag_info(self, final: bool) -> dict[str, Any]:
        topics = list(self._topics.values())
        counts = {t.name: (t.accepted if final else t.on_disk) for t in topics}
        total = sum(counts.values())
        start = self._start_ns or 0
        duration = max(0, self._end_ns - start) if self._start_ns is not None else 0
        custom = dict(self._custom)
        custom[STATE_KEY] = "complete" if final else "recording"
        custom[ACCEPTED_KEY] = json.dumps(
            {t.name: t.accepted for t in topics}, separators=(",", ":")
        )
        custom[UPDATED_KEY] = str(time.time_ns())
        return bag_info(
            file_name=self.file_name,
            start_ns=start,
            duration_ns=duration,
            message_count=total,
            topics=[
                topic_entry(t.name, t.type, t.qos, t.type_hash, counts[t.name]) for t in topics
            ],
            custom=custom,
        )

    def _write_metadata(self, final: bool) -> None:
        write_metadata(self.metadata_path, self._bag_info(final), self._metadata_text)
        self._last_progress = time.monotonic()
