"""Read rosbag2 MCAP bags, also damaged ones: no metadata.yaml, no footer, bad chunks.

``BagReader(bag_dir)`` reads metadata.yaml (if any) and each MCAP file's summary; a file without
a valid footer (an interrupted recording) is scanned chunk by chunk instead, keeping every
complete chunk whose CRC checks.  A file with a valid summary is trusted until its chunks are
read: :meth:`BagReader.verify` (and any full pass of :meth:`BagReader.records`) checks every
chunk's CRC, and a file with damaged chunks is then no longer ``complete`` (its counts become
the readable ones; the summary's are kept as ``expected_counts``).  Degraded reads are listed
in ``warnings`` (and issued as :class:`BagWarning`); anything unreadable raises
:class:`BagError` with one line naming the file, the problem and the fix.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from mcap.records import Channel, Schema

from .bag_types import FileInfo, RawMessage, TopicInfo, metadata_problem
from .cdr import deserialize
from .errors import BagError, BagWarning, recover_hint
from .inference import infer_channels
from .mcap_scan import ScanState, has_footer, probe, scan_records
from .metadata import ACCEPTED_KEY, STATE_KEY, bag_info_of, load_yaml, parse_qos_text
from .writer import PROGRESS_SUFFIX


class BagReader:
    """A rosbag2 bag directory (or a single ``.mcap`` file) opened for reading."""

    def __init__(self, bag_dir: str | Path, *, warn: bool = True) -> None:
        self.path = Path(bag_dir)
        self.warnings: list[str] = []
        self.metadata: dict[str, Any] | None = None
        self.files: list[FileInfo] = []
        self.topics: dict[str, TopicInfo] = {}
        self._warn = warn
        self._open()

    # -- opening ---------------------------------------------------------------------------

    def _warning(self, text: str) -> None:
        self.warnings.append(text)
        if self._warn:
            warnings.warn(text, BagWarning, stacklevel=3)

    def _open(self) -> None:
        p = self.path
        if not p.exists():
            raise BagError(p, "does not exist", "give the path of a bag directory")
        if p.is_file():
            if ".mcap" not in p.name:
                raise BagError(
                    p,
                    "is a file, not a bag directory",
                    "give the directory that holds metadata.yaml and the .mcap file",
                )
            self.bag_dir = p.parent
            paths = [p]
        else:
            self.bag_dir = p
            paths = self._paths_from_dir(p)
        for path in paths:
            self.files.append(self._open_file(path))
        self._merge_metadata_topics()

    def _paths_from_dir(self, d: Path) -> list[Path]:
        meta = d / "metadata.yaml"
        mcaps = sorted(d.glob("*.mcap"))
        if meta.is_file():
            info = self._read_metadata(meta)
            if info is not None:
                self.metadata = info
                storage = str(info.get("storage_identifier", "mcap"))
                if storage != "mcap":
                    raise BagError(
                        meta,
                        f"storage {storage!r} is not supported, only mcap",
                        f"convert it: ros2 bag convert -i {d} -o out.yaml (storage_id: mcap)",
                    )
                rel = [str(x) for x in info.get("relative_file_paths") or []]
                if rel:
                    paths = [d / r for r in rel]
                    missing = [x for x in paths if not x.is_file()]
                    if missing and len(missing) == len(paths) and mcaps:
                        self._warning(
                            f"{meta}: lists {', '.join(rel)} but the directory holds "
                            f"{', '.join(x.name for x in mcaps)}; reading those"
                        )
                        return mcaps
                    for x in missing:
                        raise BagError(
                            x,
                            "is listed in metadata.yaml but missing",
                            "restore the file, or delete metadata.yaml and run "
                            f"`nbvs bag recover {d}`",
                        )
                    return paths
        if not mcaps:
            if not any(d.iterdir()):
                raise BagError(
                    d,
                    "is an empty directory, not a bag",
                    "the recorder wrote nothing; give the path of a recorded bag",
                )
            raise BagError(
                d,
                "is not a rosbag2 bag (no metadata.yaml and no .mcap file)",
                "give the directory created by the recorder",
            )
        if self.metadata is None:
            why = "has no metadata.yaml" if not meta.exists() else "has an unreadable metadata.yaml"
            self._warning(
                f"{d}: {why}; reading the MCAP file(s) directly ({recover_hint(d)} to rebuild it)"
            )
        return mcaps

    def _read_metadata(self, meta: Path) -> dict[str, Any] | None:
        try:
            doc = load_yaml(meta.read_text(encoding="utf-8"))
        except Exception as exc:  # noqa: BLE001 - YAML errors of all kinds
            self._warning(f"{meta}: not valid YAML ({type(exc).__name__}); ignoring it")
            return None
        info = bag_info_of(doc)
        if info is None:
            self._warning(f"{meta}: no rosbag2_bagfile_information; ignoring it")
            return None
        problem = metadata_problem(info)
        if problem:
            self._warning(f"{meta}: {problem}; ignoring it")
            return None
        return info

    def _open_file(self, path: Path) -> FileInfo:
        problem = probe(path)
        if problem:
            raise BagError(
                path,
                problem,
                "nothing was recorded in it; record again"
                if "empty" in problem
                else "this is not a recorded bag file",
            )
        size = path.stat().st_size
        if has_footer(path):
            info = self._from_summary(path, size)
            if info is not None:
                return info
        st = ScanState()
        for _ in scan_records(path, st, None, want_messages=False):
            pass
        seeds = infer_channels(st, self.metadata, self.custom_data) if st.orphans else None
        if seeds is not None:  # scan again, now knowing the channels of the damaged chunk
            damage = st.damage
            st = ScanState(schemas=dict(seeds[0]), channels=dict(seeds[1]))
            for _ in scan_records(path, st, None, want_messages=False):
                pass
            st.damage = damage + [
                f"the channels of {len(seeds[1])} topic(s) were defined in a damaged chunk; "
                "taken from metadata.yaml"
            ]
        orphaned = sum(st.orphans.values())
        if st.header is None and not st.chunks:
            raise BagError(path, "has no readable MCAP header", "this is not a recorded bag file")
        problem = st.stop if not st.footer else "has a damaged summary"
        if st.bad_chunks:
            problem += f"; {st.bad_chunks} damaged chunk(s) skipped ({'; '.join(st.damage)})"
        if orphaned:
            problem += (
                f"; {orphaned} messages of channels defined in a damaged chunk are unreadable"
            )
        self._warning(
            f"{path}: {problem}; read {sum(st.counts.values())} messages from "
            f"{st.chunks} complete chunk(s) — {recover_hint(self.bag_dir)}"
        )
        fi = FileInfo(
            path,
            size,
            False,
            problem,
            sum(st.counts.values()),
            st.chunks,
            st.bad_chunks,
            st.readable_bytes,
            st.start_ns or 0,
            st.end_ns,
            st.header.library if st.header else "",
            st.header.profile if st.header else "",
            verified=True,
            damage=list(st.damage),
            _schemas=dict(seeds[0]) if seeds else {},
            _channels=dict(seeds[1]) if seeds else {},
        )
        self._add_channels(st.schemas, st.channels, st.counts)
        return fi

    def _from_summary(self, path: Path, size: int) -> FileInfo | None:
        try:
            with path.open("rb") as f:
                reader = make_reader(f)
                header = reader.get_header()
                summary = reader.get_summary()
        except Exception:  # noqa: BLE001 - a damaged footer/summary: fall back to a scan
            return None
        if summary is None or summary.statistics is None:
            return None
        stats = summary.statistics
        counts = dict(stats.channel_message_counts)
        self._add_channels(summary.schemas, summary.channels, counts)
        expected: dict[str, int] = {}
        for cid, chan in summary.channels.items():
            expected[chan.topic] = expected.get(chan.topic, 0) + counts.get(cid, 0)
        return FileInfo(
            path,
            size,
            True,
            "",
            stats.message_count,
            stats.chunk_count,
            0,
            size,
            stats.message_start_time,
            stats.message_end_time,
            header.library,
            header.profile,
            summary=True,
            expected_counts=expected,
            _schemas=dict(summary.schemas),
            _channels=dict(summary.channels),
        )

    def _add_channels(
        self, schemas: dict[int, Schema], channels: dict[int, Channel], counts: dict[int, int]
    ) -> None:
        for cid, chan in channels.items():
            schema = schemas.get(chan.schema_id)
            t = self.topics.get(chan.topic)
            if t is None:
                t = self.topics[chan.topic] = TopicInfo(
                    name=chan.topic,
                    type=schema.name if schema else "",
                    serialization_format=chan.message_encoding,
                    offered_qos_profiles=parse_qos_text(
                        chan.metadata.get("offered_qos_profiles", "")
                    ),
                    type_hash=chan.metadata.get("topic_type_hash", ""),
                    definition=schema.data.decode("utf-8", "replace") if schema else "",
                    channel_metadata=dict(chan.metadata),
                )
            t.count += counts.get(cid, 0)

    def _merge_metadata_topics(self) -> None:
        if self.metadata is None:
            return
        for entry in self.metadata.get("topics_with_message_count") or []:
            tm = (entry or {}).get("topic_metadata") or {}
            name = tm.get("name")
            if not name:
                continue
            t = self.topics.get(name)
            qos = tm.get("offered_qos_profiles")
            if isinstance(qos, str):
                qos = parse_qos_text(qos)
            if t is None:
                self.topics[name] = TopicInfo(
                    name=name,
                    type=str(tm.get("type", "")),
                    count=0,
                    serialization_format=str(tm.get("serialization_format", "cdr")),
                    offered_qos_profiles=qos or [],
                    type_hash=str(tm.get("type_description_hash", "")),
                    in_file=False,
                )
            else:
                if not t.offered_qos_profiles and qos:
                    t.offered_qos_profiles = qos
                if not t.type_hash:
                    t.type_hash = str(tm.get("type_description_hash", ""))
        if self.state == "recording" and self.complete_files:
            self._warning(
                f"{self.bag_dir / 'metadata.yaml'}: says the recording is still in "
                "progress but the MCAP file is complete"
            )

    # -- properties ----------------------------------------------------------------------------

    @property
    def custom_data(self) -> dict[str, str]:
        """metadata.yaml ``custom_data`` (empty without metadata)."""
        cd = (self.metadata or {}).get("custom_data") or {}
        return {str(k): str(v) for k, v in cd.items()} if isinstance(cd, dict) else {}

    @property
    def state(self) -> str:
        """'complete', 'recording' (the writer never closed) or 'unknown' (foreign writer)."""
        return self.custom_data.get(STATE_KEY, "unknown")

    @property
    def accepted_counts(self) -> dict[str, int] | None:
        """Messages the writer had accepted per topic when it last left a hint, if known.

        The larger of metadata.yaml's ``nbvs.accepted_counts`` and the ``.progress`` sidecar.
        """
        hints: list[str] = []
        if self.custom_data.get(ACCEPTED_KEY):
            hints.append(self.custom_data[ACCEPTED_KEY])
        for fi in self.files:
            side = fi.path.with_name(fi.path.name.split(".mcap")[0] + ".mcap" + PROGRESS_SUFFIX)
            try:
                hints.append(side.read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError):
                pass
        out: dict[str, int] | None = None
        for raw in hints:
            try:
                counts = {str(k): int(v) for k, v in json.loads(raw).items()}
            except (ValueError, AttributeError, TypeError):
                continue
            out = out or {}
            for k, v in counts.items():
                out[k] = max(out.get(k, 0), v)
        return out

    @property
    def complete_files(self) -> bool:
        return all(f.complete for f in self.files)

    @property
    def complete(self) -> bool:
        """Every file has its footer and metadata.yaml exists and is final."""
        return self.complete_files and self.metadata is not None and self.state != "recording"

    @property
    def counts(self) -> dict[str, int]:
        """Readable messages per topic."""
        return {name: t.count for name, t in self.topics.items()}

    @property
    def message_count(self) -> int:
        return sum(f.message_count for f in self.files)

    @property
    def start_ns(self) -> int:
        starts = [f.start_ns for f in self.files if f.message_count]
        return min(starts) if starts else 0

    @property
    def end_ns(self) -> int:
        ends = [f.end_ns for f in self.files if f.message_count]
        return max(ends) if ends else 0

    @property
    def duration_ns(self) -> int:
        return max(0, self.end_ns - self.start_ns)

    # -- messages ------------------------------------------------------------------------------

    def _check_topics(self, topics: Iterable[str] | str | None) -> set[str] | None:
        if topics is None:
            return None
        wanted = {topics} if isinstance(topics, str) else set(topics)
        unknown = sorted(wanted - set(self.topics))
        if unknown:
            raise BagError(
                self.bag_dir,
                f"no topic {', '.join(unknown)} in this bag",
                f"topics are: {', '.join(sorted(self.topics)) or '(none)'}",
            )
        return wanted

    def records(self, topics: Iterable[str] | str | None = None) -> Iterator[RawMessage]:
        """Every readable message in file order, with publish time and sequence.

        A full pass also verifies the files read from their summary (see :meth:`verify`).
        """
        wanted = self._check_topics(topics)
        for fi in self.files:
            st = self._seeded_state(fi)
            for chan, msg in scan_records(fi.path, st, wanted, want_messages=True):
                schema = st.schemas.get(chan.schema_id)
                yield RawMessage(
                    chan.topic,
                    schema.name if schema else "",
                    msg.log_time,
                    msg.data,
                    msg.publish_time,
                    msg.sequence,
                )
            self._checked(fi, st)

    def verify(self) -> bool:
        """Read every chunk of the files read from their summary and check its CRC.

        A file with a damaged chunk (or one the summary promises but the data does not hold)
        becomes incomplete: ``problem`` says which chunks and how many messages, the counts
        become the readable ones.  True if every file is intact.  Done once per file.
        """
        for fi in self.files:
            if not fi.verified:
                st = self._seeded_state(fi)
                for _ in scan_records(fi.path, st, None, want_messages=False):
                    pass
                self._checked(fi, st)
        return not any(fi.damage for fi in self.files)

    def _seeded_state(self, fi: FileInfo) -> ScanState:
        st = ScanState()
        st.schemas.update(fi._schemas)
        st.channels.update(fi._channels)
        return st

    def _checked(self, fi: FileInfo, st: ScanState) -> None:
        """After a full scan of ``fi``: a summarised file that reads short is damaged."""
        if fi.verified:
            return
        fi.verified = True
        scanned: dict[str, int] = {}
        for cid, n in st.counts.items():
            chan = st.channels.get(cid)
            if chan is not None:
                scanned[chan.topic] = scanned.get(chan.topic, 0) + n
        expected = fi.expected_counts or {}
        short = {t: n - scanned.get(t, 0) for t, n in expected.items() if n > scanned.get(t, 0)}
        if not (st.bad_chunks or short or not st.footer):
            return
        fi.damage = list(st.damage) or [st.stop or "the data section reads short of the summary"]
        lost = sum(short.values())
        fi.complete = False
        fi.problem = (
            f"damaged, {lost} of {sum(expected.values())} messages unreadable: "
            + "; ".join(fi.damage)
        )
        fi.bad_chunks = max(fi.bad_chunks, st.bad_chunks)
        fi.chunks = st.chunks
        fi.message_count = sum(scanned.values())
        fi.start_ns = st.start_ns or 0
        fi.end_ns = st.end_ns
        for name, t in self.topics.items():
            if name in expected:
                t.count += scanned.get(name, 0) - expected[name]
        self._warning(f"{fi.path}: {fi.problem} — {recover_hint(self.bag_dir)}")

    def messages(
        self, topics: Iterable[str] | str | None = None
    ) -> Iterator[tuple[str, str, int, bytes]]:
        """(topic, type, log_time_ns, serialized bytes) of every readable message, file order."""
        for r in self.records(topics):
            yield r.topic, r.type, r.log_time_ns, r.data

    def deserialized(
        self, topics: Iterable[str] | str | None = None
    ) -> Iterator[tuple[str, int, Any]]:
        """(topic, log_time_ns, message object) of every readable message."""
        for topic, typ, t, data in self.messages(topics):
            yield topic, t, deserialize(typ, data)

    deserialize = staticmethod(deserialize)
