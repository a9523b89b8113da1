"""Rebuild a readable bag from what an interrupted recorder left on disk.

``recover(bag_dir)`` keeps recorded data: a damaged ``<name>.mcap`` is renamed to
``<name>.mcap.damaged`` (never deleted) and every message of its complete chunks is copied into
a new, complete ``<name>.mcap`` with the original schemas, channels and timestamps; then
``metadata.yaml`` is rewritten.  A complete MCAP without (valid) metadata.yaml only gets a new
metadata.yaml.  Lost messages are counted from the writer's progress hint
(``custom_data['nbvs.accepted_counts']`` of the in-progress metadata.yaml): a lower bound, since
messages accepted after the last metadata update are not in the hint.  A file with a valid
summary but damaged chunks (see :meth:`BagReader.verify`) is rebuilt the same way; its lost
count is exact (the summary's counts minus what was readable).

Safety: a bag whose ``.mcap`` is held by a live writer (its ``flock``, :mod:`.lock`) is refused
and left untouched.  The new files are written into a temporary directory inside the bag
directory and only renamed into place once complete, so a failure (a full disk) leaves the
directory exactly as it was.
"""

from __future__ import annotations

import errno
import shutil
import tempfile
import warnings
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

from .bag_types import TopicInfo
from .errors import BagError, BagWarning
from .lock import exclusive
from .metadata import PROGRESS_KEYS, STATE_KEY, bag_info, topic_entry, write_metadata
from .reader import BagReader
from .schema import message_definition, type_hash
from .writer import PROGRESS_SUFFIX, BagWriter

RECOVERED_KEY = "nbvs.recovered_from"
STAGING_PREFIX = ".nbvs-recover-"


@dataclass
class RecoveryReport:
    """What ``recover`` did."""

    bag_dir: Path
    action: str  # "none", "metadata", "rewritten"
    recovered: dict[str, int] = field(default_factory=dict)
    lost: dict[str, int] | None = None  # None: no count hint was left
    damaged_files: list[Path] = field(default_factory=list)
    new_files: list[Path] = field(default_factory=list)
    discarded_bytes: int = 0
    notes: list[str] = field(default_factory=list)

    @property
    def recovered_total(self) -> int:
        return sum(self.recovered.values())

    @property
    def lost_total(self) -> int | None:
        return None if self.lost is None else sum(self.lost.values())

    def lines(self) -> list[str]:
        """Human-readable summary."""
        out = [
            f"bag {self.bag_dir}: "
            + {
                "none": "complete, nothing to recover",
                "metadata": "MCAP complete; metadata.yaml rebuilt",
                "rewritten": "rebuilt from the complete chunks of the damaged file",
            }[self.action]
        ]
        for p in self.damaged_files:
            out.append(f"  kept damaged file as {p.name}")
        if self.discarded_bytes:
            out.append(
                f"  {self.discarded_bytes} bytes after the last complete chunk were unreadable"
            )
        width = max((len(t) for t in self.recovered), default=0)
        for topic, n in sorted(self.recovered.items()):
            lost = "" if self.lost is None else f"  lost >= {self.lost.get(topic, 0)}"
            out.append(f"  {topic:<{width}}  {n:>8} recovered{lost}")
        total = f"  total: {self.recovered_total} messages recovered"
        if self.lost is not None:
            total += f", at least {self.lost_total} lost"
        elif self.action == "rewritten":
            total += " (no progress hint: lost count unknown)"
        out.append(total)
        out.extend(f"  note: {n}" for n in self.notes)
        return out


def _free_name(path: Path) -> Path:
    cand = path.with_name(path.name + ".damaged")
    k = 1
    while cand.exists():
        cand = path.with_name(f"{path.name}.damaged.{k}")
        k += 1
    return cand


def _add(writer: BagWriter, t: TopicInfo) -> bool:
    """Declare ``t`` on ``writer`` with its original channel; False if no schema exists."""
    if t.in_file:
        writer.add_topic(
            t.name,
            t.type,
            t.offered_qos_profiles,
            definition=t.definition,
            type_description_hash=t.type_hash,
            metadata=t.channel_metadata,
        )
        return True
    try:  # declared in metadata.yaml only: the channel was in the lost chunk
        writer.add_topic(
            t.name,
            t.type,
            t.offered_qos_profiles,
            definition=message_definition(t.type),
            type_description_hash=t.type_hash or type_hash(t.type),
        )
    except BagError:
        return False
    return True


def recover(bag_dir: str | Path) -> RecoveryReport:
    """Make ``bag_dir`` a complete bag again (see the module docstring)."""
    bag_dir = Path(bag_dir)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BagWarning)
        reader = BagReader(bag_dir, warn=False)
        if reader.path.is_file():
            raise BagError(
                bag_dir,
                "recover needs the bag directory, not a file",
                f"run `nbvs bag recover {reader.bag_dir}`",
            )
        with ExitStack() as locks:
            for fi in reader.files:
                locks.enter_context(exclusive(fi.path, bag_dir))
            # Read again under the locks: a writer may have closed the bag since.
            reader = BagReader(bag_dir, warn=False)
            for stale in bag_dir.glob(f"{STAGING_PREFIX}*"):  # left by a killed recover
                shutil.rmtree(stale, ignore_errors=True)
            reader.verify()
            try:
                return _recover(reader, bag_dir)
            except OSError as exc:
                raise _write_error(bag_dir, exc) from None


def _write_error(bag_dir: Path, exc: OSError) -> BagError:
    why = exc.strerror or str(exc)
    where = ""
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        what, fix = "cannot write the recovered bag", "free disk space"
    else:
        what, fix = "recovery failed", "fix the cause (permissions, file system)"
        if exc.filename and STAGING_PREFIX not in str(exc.filename):
            where = f" at {exc.filename}"
    return BagError(
        bag_dir,
        f"{what} ({why}{where}); the bag directory was left as it was",
        f"{fix} and run `nbvs bag recover {bag_dir}` again",
    )


class _Staging:
    """A temporary directory in the bag directory; :meth:`commit` renames its files into place.

    Renames within one file system need no space, so once the new files are complete the
    swap cannot fail for want of it; if a rename fails anyway, the ones done are undone.
    """

    def __init__(self, bag_dir: Path) -> None:
        self.bag_dir = bag_dir
        self.path = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=bag_dir))

    def commit(self, retire: list[Path]) -> dict[Path, Path]:
        """Rename each of ``retire`` (if it exists) to a free ``.damaged`` name, then move the
        staged files into the bag directory; returns old -> new name of what was retired."""
        done: list[tuple[Path, Path]] = []
        retired: dict[Path, Path] = {}
        try:
            for p in retire:
                if p.exists():
                    to = _free_name(p)
                    p.rename(to)
                    done.append((p, to))
                    retired[p] = to
            for staged in sorted(self.path.iterdir()):
                to = self.bag_dir / staged.name
                if to.exists():
                    raise FileExistsError(errno.EEXIST, "would overwrite", str(to))
                staged.rename(to)
                done.append((staged, to))
        except BaseException:  # also Ctrl-C between two renames
            for src, dst in reversed(done):
                dst.rename(src)
            raise
        self.discard()
        return retired

    def discard(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)


def _staged(bag_dir: Path, build: Callable[[Path], None], retire: list[Path]) -> dict[Path, Path]:
    """Run ``build(staging_dir)``, then commit (see :class:`_Staging`); on error discard."""
    staging = _Staging(bag_dir)
    try:
        build(staging.path)
        return staging.commit(retire)
    finally:
        if staging.path.exists():
            staging.discard()


def _recover(reader: BagReader, bag_dir: Path) -> RecoveryReport:
    hint = reader.accepted_counts
    for f in reader.files:  # a closed file whose chunks are damaged: the summary is exact
        if f.expected_counts is not None and f.damage:
            hint = dict(hint or {})
            for topic, n in f.expected_counts.items():
                hint[topic] = max(hint.get(topic, 0), n)
    custom = {k: v for k, v in reader.custom_data.items() if k not in PROGRESS_KEYS}
    report = RecoveryReport(bag_dir, "none")

    if reader.complete:
        report.recovered = reader.counts
        return report
    if len(reader.files) != 1:
        raise BagError(
            bag_dir,
            f"has {len(reader.files)} MCAP files; recover handles single-file bags only",
            "recover each file in its own directory",
        )
    fi = reader.files[0]
    meta = bag_dir / "metadata.yaml"
    progress = fi.path.with_name(fi.path.name + PROGRESS_SUFFIX)

    if fi.complete:
        report.action = "metadata"
        _staged(bag_dir, lambda tmp: _write_metadata_only(reader, custom, tmp), [meta, progress])
        report.recovered = reader.counts
        report.new_files.append(meta)
        if hint is not None:
            report.lost = {t: max(0, n - reader.counts.get(t, 0)) for t, n in hint.items()}
        return report

    report.action = "rewritten"
    report.discarded_bytes = max(0, fi.size - fi.readable_bytes)
    original_name = fi.path.name
    damaged_name = _free_name(fi.path).name
    skipped: set[str] = set()
    counts: dict[str, int] = {}

    def build(tmp: Path) -> None:
        writer = BagWriter(tmp, file_name=original_name, progress_file=False)
        try:
            for t in reader.topics.values():
                if not _add(writer, t):
                    skipped.add(t.name)
                    report.notes.append(f"{t.name}: no schema of {t.type} available; not declared")
            for k, v in custom.items():
                writer.set_custom_data(k, v)
            writer.set_custom_data(RECOVERED_KEY, damaged_name)
            for r in reader.records():
                writer.write(r.topic, r.data, r.log_time_ns, r.publish_time_ns, r.sequence)
            writer.close()
        finally:
            if not writer.closed:
                try:
                    writer.close()
                except OSError:
                    pass  # the first error is the one to report
        counts.update(writer.counts)

    retired = _staged(bag_dir, build, [fi.path, meta, progress])
    report.damaged_files.append(retired[fi.path])
    report.new_files.append(bag_dir / original_name)
    report.recovered = {name: n for name, n in counts.items() if name not in skipped}
    if hint is not None:
        report.lost = {t: max(0, n - report.recovered.get(t, 0)) for t, n in hint.items()}
    if fi.bad_chunks:
        report.notes.append(
            f"{fi.bad_chunks} damaged chunk(s) skipped: {'; '.join(fi.damage) or 'CRC mismatch'}"
        )
    return report


def _write_metadata_only(reader: BagReader, custom: dict[str, str], out_dir: Path) -> None:
    """metadata.yaml for a complete MCAP file (from its summary), written into ``out_dir``."""
    fi = reader.files[0]
    custom = dict(custom)
    custom[STATE_KEY] = "complete"
    info = bag_info(
        file_name=fi.path.name,
        start_ns=fi.start_ns,
        duration_ns=max(0, fi.end_ns - fi.start_ns),
        message_count=fi.message_count,
        topics=[
            topic_entry(
                t.name, t.type, t.offered_qos_profiles, t.type_hash, t.count, t.serialization_format
            )
            for t in reader.topics.values()
            if t.in_file
        ],
        custom=custom,
    )
    write_metadata(out_dir / "metadata.yaml", info)
