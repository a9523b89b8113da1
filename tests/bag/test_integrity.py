"""Damage inside a bag: resynchronising after a broken record, CRC failures under an intact
summary.  ``info``, ``recover`` and the reader must agree, and recovery must keep every intact
chunk.  Truths: the messages written per chunk (explicit flushes), the chunk layout as
``mcap``'s own stream reader sees it in the undamaged file, ``rosbags`` on the result.
"""

from __future__ import annotations

import shutil
import struct
import warnings
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from nbvs_ros.bag import BagReader, BagWarning, BagWriter, recover
from nbvs_ros.commands import bag as bag_cmd

from . import run_interop

pytestmark = pytest.mark.fault

N_CHUNKS = 30
PER_CHUNK = 6  # messages per chunk, alternating between two topics
TOPICS = ("/nbvs/session", "/nbvs/log")


def _write(bag_dir: Path) -> list[list[tuple[str, int, bytes]]]:
    """A closed bag of exactly N_CHUNKS chunks; returns the messages of each chunk."""
    from std_msgs.msg import String

    from nbvs_ros.bag import serialize

    chunks: list[list[tuple[str, int, bytes]]] = []
    with BagWriter(bag_dir, chunk_size_bytes=1 << 30, flush_interval_s=1e9) as w:
        for t in TOPICS:
            w.add_topic(t, "std_msgs/msg/String")
        for c in range(N_CHUNKS):
            chunk = []
            for k in range(PER_CHUNK):
                i = c * PER_CHUNK + k
                topic = TOPICS[i % 2]
                data = serialize(String(data=f"message {i:04d} " + "x" * (50 + i % 7)))
                w.write(topic, data, 1_000_000 + i)
                chunk.append((topic, 1_000_000 + i, bytes(data)))
            w.flush()
            chunks.append(chunk)
    return chunks


def _chunk_layout(mcap: Path) -> list[tuple[int, int]]:
    """(offset, number of messages) of every chunk, from mcap's own summary and chunk reader."""
    with mcap.open("rb") as f:
        offsets = [ci.chunk_start_offset for ci in make_reader(f).get_summary().chunk_indexes]
    with mcap.open("rb") as f:
        counts = [
            sum(isinstance(r, Message) for r in breakup_chunk(rec, validate_crc=True))
            for rec in StreamReader(f, emit_chunks=True).records
            if isinstance(rec, Chunk)
        ]
    return list(zip(offsets, counts, strict=True))


@pytest.fixture(scope="module")
def original(tmp_path_factory) -> tuple[Path, list[list[tuple[str, int, bytes]]]]:
    d = tmp_path_factory.mktemp("integrity") / "orig"
    chunks = _write(d)
    layout = _chunk_layout(d / "orig_0.mcap")
    assert [n for _, n in layout] == [PER_CHUNK] * N_CHUNKS  # the writer's chunking is as meant
    return d, chunks


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    old, new = dst / f"{src.name}_0.mcap", dst / f"{dst.name}_0.mcap"
    old.rename(new)
    meta = dst / "metadata.yaml"
    meta.write_text(meta.read_text().replace(old.name, new.name))
    return new


def _damage(mcap: Path, how: str, chunk: int) -> None:
    data = bytearray(mcap.read_bytes())
    start, _ = _LAYOUTS[0][chunk]
    if how == "length":  # the chunk record's length field
        data[start + 1 : start + 9] = struct.pack("<Q", 0x0123_4567_89AB)
    elif how == "length_small":  # a plausible, in-range but wrong length
        (length,) = struct.unpack_from("<Q", data, start + 1)
        data[start + 1 : start + 9] = struct.pack("<Q", length - 17)
    elif how == "flip":  # one byte inside the chunk's records
        (length,) = struct.unpack_from("<Q", data, start + 1)
        data[start + 9 + length - 20] ^= 0x5A
    elif how == "header":  # the MCAP Header record's length (right after the magic)
        data[9:17] = struct.pack("<Q", 10**9)
    else:
        raise AssertionError(how)
    mcap.write_bytes(bytes(data))


_LAYOUTS: dict[int, list[tuple[int, int]]] = {}  # the original's chunk layout (copies share it)


def _expected(chunks: list[list[tuple[str, int, bytes]]], lost: set[int]) -> list[tuple]:
    return [m for c, msgs in enumerate(chunks) if c not in lost for m in msgs]


def _read(d: Path) -> list[tuple]:
    return [(t, ts, bytes(data)) for t, _typ, ts, data in BagReader(d, warn=False).messages()]


@pytest.mark.parametrize(
    ("how", "chunk", "lost"),
    [
        ("length", 3, {3}),
        ("length_small", 3, {3}),
        ("flip", 3, {3}),
        ("flip", 0, {0}),  # the chunk that defines the channels: the summary still has them
        ("header", 0, set()),
    ],
)
def test_recover_keeps_every_intact_chunk(
    original, tmp_path: Path, capsys, how: str, chunk: int, lost: set[int]
) -> None:
    src, chunks = original
    _LAYOUTS.setdefault(0, _chunk_layout(src / "orig_0.mcap"))
    d = tmp_path / "bag"
    mcap = _copy(src, d)
    _damage(mcap, how, chunk)
    before = mcap.read_bytes()
    n_lost = sum(len(chunks[c]) for c in lost)
    total = N_CHUNKS * PER_CHUNK

    # info: reads every chunk, so it reports the damage the summary does not know about
    assert bag_cmd.main(["info", str(d)]) == 0
    out, err = capsys.readouterr()
    assert "(DAMAGED)" in out and "(complete)" not in out
    assert f"{n_lost} of {total} messages unreadable" in out
    assert f"fix: run `nbvs bag recover {d}`" in out
    assert f"messages:   {total - n_lost}" in out
    assert err.startswith("warning: ") and "damaged" in err

    # the reader agrees with info, also on the path analyze/report take (messages(), warning)
    r = BagReader(d, warn=False)
    assert not r.verify() and not r.complete
    assert sum(r.counts.values()) == total - n_lost
    with pytest.warns(BagWarning, match=f"{n_lost} of {total} messages unreadable"):
        assert len(list(BagReader(d).messages())) == total - n_lost

    assert bag_cmd.main(["recover", str(d)]) == 0
    out, _ = capsys.readouterr()
    assert "rebuilt" in out and f"total: {total - n_lost} messages recovered" in out
    assert (d / "bag_0.mcap.damaged").read_bytes() == before  # the damaged file is kept as is
    assert _read(d) == _expected(chunks, lost)

    fixed = BagReader(d, warn=False)
    assert fixed.verify() and fixed.complete and not fixed.warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error", BagWarning)  # what analyze reads now warns of nothing
        assert len(list(BagReader(d).messages())) == total - n_lost
    ext = run_interop(d)  # an independent reader of the result
    want = {t: sum(1 for m in _expected(chunks, lost) if m[0] == t) for t in TOPICS}
    assert ext["counts"] == want and ext["decoded"] == {t: n for t, n in want.items() if n}

    assert bag_cmd.main(["info", str(d)]) == 0
    out, err = capsys.readouterr()
    assert "(complete)" in out and "missing:" not in out and err == ""
    assert bag_cmd.main(["recover", str(d)]) == 0
    assert "nothing to recover" in capsys.readouterr().out


@pytest.mark.parametrize(("how", "chunk"), [("length", 5), ("flip", 0), ("length", 0)])
def test_interrupted_bag_with_a_damaged_chunk_keeps_the_others(
    original, tmp_path: Path, how: str, chunk: int
) -> None:
    """An interrupted recording (no footer, no summary) with a damaged chunk in the middle.

    Chunk 0 also holds the only Schema and Channel records of the file; the channels are then
    taken from metadata.yaml (same order as the writer registered them)."""
    src, chunks = original
    _LAYOUTS.setdefault(0, _chunk_layout(src / "orig_0.mcap"))
    d = tmp_path / "cut"
    mcap = _copy(src, d)
    _damage(mcap, how, chunk)
    start_20, _ = _LAYOUTS[0][20]
    with mcap.open("r+b") as f:
        f.truncate(start_20 + 40)  # chunk 20 cut off: chunks 20.. are gone
    lost = {chunk} | set(range(20, N_CHUNKS))
    report = recover(d)
    assert report.action == "rewritten"
    assert _read(d) == _expected(chunks, lost)
    assert report.recovered_total == (N_CHUNKS - len(lost)) * PER_CHUNK
    fixed = BagReader(d, warn=False)
    assert fixed.verify() and fixed.complete
    ext = run_interop(d)  # self-describing: rosbags decodes every message from its schema
    assert sum(ext["decoded"].values()) == (N_CHUNKS - len(lost)) * PER_CHUNK
