"""Damaged bags: SIGKILLed recorder, truncation, garbage, missing metadata, non-bags."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from nbvs_ros.bag import BagError, BagReader, BagWarning, recover, signal_block_info
from nbvs_ros.commands import bag as bag_cmd

from . import REPO, run_interop, start_child_writer, wait_for_size, write_sample_bag

CHUNK = 256 * 1024
N = 2000  # samples per block: 16 kB, ~16 blocks per chunk


def _kill_mid_run(bag_dir: Path) -> None:
    proc = start_child_writer(bag_dir, CHUNK, N)
    try:
        wait_for_size(bag_dir / f"{bag_dir.name}_0.mcap", 12 * CHUNK, proc)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL


@pytest.mark.slow
def test_sigkilled_writer_loses_at_most_the_last_chunk(tmp_path: Path) -> None:
    d = tmp_path / "killed"
    _kill_mid_run(d)
    mcap = d / "killed_0.mcap"
    size = mcap.stat().st_size
    hint = BagReader(d, warn=False).accepted_counts
    assert hint is not None and hint["/nbvs/force"] > 0

    with pytest.warns(BagWarning, match="recover"):
        r = BagReader(d)
    assert not r.complete and r.state == "recording" and not r.files[0].complete
    n_read = r.counts["/nbvs/force"]
    assert n_read > 0 and hint["/nbvs/force"] - n_read <= CHUNK // (8 * N) + 1

    report = recover(d)
    assert report.action == "rewritten"
    assert (d / "killed_0.mcap.damaged").stat().st_size == size  # kept untouched
    assert report.recovered["/nbvs/force"] == n_read
    assert report.lost is not None
    # The progress hint is rewritten after each message, so SIGKILL can land between a
    # message reaching disk and its hint: the hint may lag the disk by one (never lead).
    assert hint["/nbvs/force"] >= n_read - 1
    assert report.lost["/nbvs/force"] == max(0, hint["/nbvs/force"] - n_read)
    assert any("lost" in line for line in report.lines())

    fixed = BagReader(d)
    assert fixed.complete and not fixed.warnings
    assert fixed.counts["/nbvs/force"] == n_read and fixed.counts["/nbvs/session"] == 1
    assert fixed.custom_data["session_id"] == "s-kill"
    infos = [signal_block_info(m[3]) for m in fixed.messages("/nbvs/force")]
    assert [b.block_index for b in infos] == list(range(n_read))  # no hole: whole chunks only
    assert [b.first_sample_index for b in infos] == [i * N for i in range(n_read)]
    out = run_interop(d)
    assert out["counts"] == fixed.counts and out["samples"]["/nbvs/force"] == n_read * N

    again = recover(d)  # idempotent: a complete bag is left alone
    assert again.action == "none" and again.recovered == fixed.counts


@pytest.fixture
def good(tmp_path: Path) -> tuple[Path, list]:
    d = tmp_path / "good"
    return d, write_sample_bag(d, chunk_size_bytes=20_000)


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    old = dst / f"{src.name}_0.mcap"
    new = dst / f"{dst.name}_0.mcap"
    old.rename(new)
    meta = dst / "metadata.yaml"
    meta.write_text(meta.read_text().replace(old.name, new.name))
    return new


def test_truncated_file_reads_complete_chunks_and_recovers(good, tmp_path: Path) -> None:
    src, written = good
    d = tmp_path / "trunc"
    mcap = _copy(src, d)
    with mcap.open("r+b") as f:
        f.truncate(mcap.stat().st_size // 2)
    with pytest.warns(BagWarning, match=r"truncated|footer"):
        r = BagReader(d)
    got = list(r.messages())
    assert 0 < len(got) < len(written) and got == written[: len(got)]
    report = recover(d)
    assert report.recovered_total == len(got) and report.discarded_bytes > 0
    assert report.lost_total == len(written) - len(got)  # counts of the closed writer
    assert list(BagReader(d).messages()) == got


def test_corrupt_chunk_is_skipped_by_crc(good, tmp_path: Path) -> None:
    src, written = good
    d = tmp_path / "flip"
    mcap = _copy(src, d)
    data = bytearray(mcap.read_bytes())
    mid = len(data) // 2
    data[mid : mid + 64] = os.urandom(64)
    mcap.write_bytes(bytes(data))
    r = BagReader(d)
    with pytest.warns(BagWarning, match="CRC"):
        got = list(r.messages())
    assert len(got) < len(written)
    assert all(m in written for m in got)


def test_garbage_file_is_a_clear_error(tmp_path: Path) -> None:
    d = tmp_path / "junk"
    d.mkdir()
    (d / "junk_0.mcap").write_bytes(os.urandom(5000))
    with pytest.raises(BagError, match="not an MCAP file") as info:
        BagReader(d)
    assert "junk_0.mcap" in str(info.value) and "\n" not in str(info.value)


def test_empty_mcap_file_is_a_clear_error(tmp_path: Path) -> None:
    d = tmp_path / "zero"
    d.mkdir()
    (d / "zero_0.mcap").write_bytes(b"")
    with pytest.raises(BagError, match="empty"):
        BagReader(d)


def test_missing_metadata_falls_back_to_the_mcap_summary(good, tmp_path: Path) -> None:
    src, written = good
    d = tmp_path / "nometa"
    _copy(src, d)
    (d / "metadata.yaml").unlink()
    with pytest.warns(BagWarning, match="no metadata.yaml"):
        r = BagReader(d)
    assert r.complete_files and not r.complete
    assert list(r.messages()) == written
    report = recover(d)
    assert report.action == "metadata" and report.recovered_total == len(written)
    info = yaml.safe_load((d / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == len(written) and info["version"] == 9
    assert BagReader(d).complete
    assert sum(run_interop(d)["counts"].values()) == len(written)


def test_unreadable_metadata_yaml_is_ignored_with_a_warning(good, tmp_path: Path) -> None:
    src, written = good
    d = tmp_path / "badmeta"
    _copy(src, d)
    (d / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n  : :")
    with pytest.warns(BagWarning, match="YAML"):
        r = BagReader(d)
    assert r.counts == BagReader(src).counts


def test_unknown_topic_is_a_clear_error(good) -> None:
    d, _ = good
    with pytest.raises(BagError, match="no topic /nope") as info:
        list(BagReader(d).messages(["/nope"]))
    assert "/nbvs/force" in str(info.value)


@pytest.mark.parametrize("case", ["missing", "empty", "notabag", "file"])
def test_non_bags_are_clear_errors(tmp_path: Path, case: str) -> None:
    p = tmp_path / case
    if case == "empty":
        p.mkdir()
    elif case == "notabag":
        p.mkdir()
        (p / "notes.txt").write_text("hello")
    elif case == "file":
        p.write_text("hello")
    with pytest.raises(BagError) as info:
        BagReader(p)
    assert str(p) in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("action", ["info", "recover"])
def test_cli_errors_are_one_line_without_traceback(tmp_path: Path, action: str) -> None:
    d = tmp_path / "junk"
    d.mkdir()
    (d / "junk_0.mcap").write_bytes(b"\x00" * 100)
    proc = subprocess.run(
        [sys.executable, "-m", "nbvs_ros.commands.bag", action, str(d)],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=60,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "junk_0.mcap" in lines[0]
    assert "Traceback" not in proc.stderr


def test_cli_error_for_empty_dir(tmp_path: Path, capsys) -> None:
    assert bag_cmd.main(["info", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "empty directory" in err[0]
