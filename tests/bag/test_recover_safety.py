"""``nbvs bag recover`` must never make things worse: it refuses a bag that is still being
recorded (the writer's flock), and a failure while writing (a full disk) leaves the bag
directory exactly as it was."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from nbvs_ros.bag import BagReader

from . import REPO, write_sample_bag

pytestmark = pytest.mark.fault

N_MESSAGES = 40

LIVE_WRITER = """
import sys, time
sys.path.insert(0, {repo!r})
from rclpy.serialization import serialize_message
from std_msgs.msg import String
from nbvs_ros.bag import BagWriter
w = BagWriter({bag!r})
w.add_topic("/nbvs/session", "std_msgs/msg/String")
for i in range({n}):
    w.write("/nbvs/session", serialize_message(String(data=f"event {{i}}")), 1000 + i)
w.flush()
print("ready", flush=True)
time.sleep(600)
"""


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "nbvs_ros.commands.bag", *args],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )


def _snapshot(d: Path) -> dict[str, bytes]:
    """Every file under ``d`` (recursively, hidden ones too) with its bytes."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _one_error_line(proc: subprocess.CompletedProcess[str]) -> str:
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    return lines[0]


def test_recover_refuses_a_bag_that_is_being_recorded(tmp_path: Path) -> None:
    d = tmp_path / "live"
    child = subprocess.Popen(
        [sys.executable, "-c", LIVE_WRITER.format(repo=str(REPO), bag=str(d), n=N_MESSAGES)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "ready", child.stderr.read()  # type: ignore[union-attr]
        before = _snapshot(d)
        assert "live_0.mcap" in before and "live_0.mcap.progress" in before

        proc = _cli("recover", str(d))
        assert _snapshot(d) == before  # nothing renamed, nothing written
        line = _one_error_line(proc)
        assert f"being recorded by PID {child.pid}" in line
        assert "stop the recorder or wait for the session to end" in line

        info = _cli("info", str(d))  # info still works, and says why not to recover now
        assert info.returncode == 0 and "being recorded" in info.stdout
        assert f"PID {child.pid}" in info.stdout
        assert _snapshot(d) == before
    finally:
        child.kill()  # SIGKILL: the kernel releases the writer's lock
        child.wait(timeout=30)
        for stream in (child.stdout, child.stderr):
            if stream is not None:
                stream.close()
    assert child.returncode == -signal.SIGKILL

    proc = _cli("recover", str(d))
    assert proc.returncode == 0, proc.stderr
    assert f"total: {N_MESSAGES} messages recovered" in proc.stdout
    fixed = BagReader(d, warn=False)
    assert fixed.complete and fixed.counts == {"/nbvs/session": N_MESSAGES}
    assert (d / "live_0.mcap.damaged").read_bytes() == before["live_0.mcap"]


# --------------------------------------------------------------------------- full disk


@pytest.fixture
def small_fs(tmp_path: Path) -> Iterator[Path]:
    """A 1 MiB tmpfs (tests run as root in CI; skipped where mounting is not permitted)."""
    mnt = tmp_path / f"fs-{uuid.uuid4().hex[:8]}"
    mnt.mkdir()
    proc = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)],
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs to fill ({proc.stderr.strip()})")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def _fill(fs: Path, leave_bytes: int) -> None:
    """Fill ``fs`` with a file outside the bag, leaving about ``leave_bytes`` free."""
    filler = fs / "filler"
    block = b"\xa5" * 65536
    with filler.open("wb", buffering=0) as f:
        try:
            while True:
                f.write(block)
        except OSError:
            pass
    size = filler.stat().st_size
    os.truncate(filler, max(0, size - leave_bytes))


@pytest.mark.parametrize("leave_bytes", [0, 64 * 1024, 128 * 1024])
def test_recover_on_a_full_disk_leaves_the_bag_as_it_was(
    tmp_path: Path, small_fs: Path, leave_bytes: int
) -> None:
    d = small_fs / "bag"
    write_sample_bag(d, chunk_size_bytes=20_000)  # about 230 kB
    mcap = d / "bag_0.mcap"
    with mcap.open("r+b") as f:  # an interrupted recording: no footer
        f.truncate(int(mcap.stat().st_size * 0.8))
    n_readable = BagReader(d, warn=False).message_count
    assert 0 < n_readable
    _fill(small_fs, leave_bytes)
    before = _snapshot(d)
    listing = sorted(os.listdir(d))

    proc = _cli("recover", str(d))
    assert sorted(os.listdir(d)) == listing and _snapshot(d) == before
    line = _one_error_line(proc)
    assert "No space left on device" in line and "free disk space" in line
    assert "left as it was" in line

    (small_fs / "filler").unlink()  # with space again, recovery works
    proc = _cli("recover", str(d))
    assert proc.returncode == 0, proc.stderr
    fixed = BagReader(d, warn=False)
    assert fixed.complete and fixed.message_count == n_readable
    assert sorted(os.listdir(d)) == sorted(
        ["bag_0.mcap", "bag_0.mcap.damaged", "metadata.yaml", "metadata.yaml.damaged"]
    )


def test_metadata_rebuild_on_a_full_disk_leaves_the_bag_as_it_was(small_fs: Path) -> None:
    d = small_fs / "bag"
    write_sample_bag(d, chunk_size_bytes=20_000)
    (d / "metadata.yaml").write_text("rosbag2_bagfile_information: [broken\n")
    _fill(small_fs, 0)
    before = _snapshot(d)
    proc = _cli("recover", str(d))
    assert _snapshot(d) == before
    assert "No space left on device" in _one_error_line(proc)


def test_file_system_without_flock_still_records_and_recovers(tmp_path: Path, monkeypatch) -> None:
    import errno
    import fcntl

    def no_flock(fd: int, op: int) -> None:
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(fcntl, "flock", no_flock)
    d = tmp_path / "nolock"
    write_sample_bag(d, chunk_size_bytes=20_000)
    mcap = d / "nolock_0.mcap"
    with mcap.open("r+b") as f:
        f.truncate(mcap.stat().st_size // 2)
    n = BagReader(d, warn=False).message_count
    from nbvs_ros.bag import recover

    assert recover(d).recovered_total == n > 0
    assert BagReader(d, warn=False).complete


@pytest.mark.parametrize("fault", [OSError, KeyboardInterrupt])
def test_a_failed_rename_while_committing_is_undone(
    tmp_path: Path, monkeypatch, fault: type[BaseException]
) -> None:
    """The last step (renaming the new files in) fails or is interrupted: all is put back."""
    import errno

    from nbvs_ros.bag import BagError, recover

    d = tmp_path / "commit"
    write_sample_bag(d, chunk_size_bytes=20_000)
    mcap = d / "commit_0.mcap"
    with mcap.open("r+b") as f:
        f.truncate(mcap.stat().st_size // 2)
    before = _snapshot(d)
    real_rename = Path.rename

    def rename(self: Path, target):  # type: ignore[no-untyped-def]
        if ".nbvs-recover-" in str(self) and self.name == "metadata.yaml":
            if fault is KeyboardInterrupt:
                raise KeyboardInterrupt
            raise OSError(errno.EIO, "Input/output error", str(self))
        return real_rename(self, target)

    monkeypatch.setattr(Path, "rename", rename)
    if fault is KeyboardInterrupt:
        with pytest.raises(KeyboardInterrupt):
            recover(d)
    else:
        with pytest.raises(BagError, match="left as it was") as info:
            recover(d)
        assert "\n" not in str(info.value) and "Input/output error" in str(info.value)
    assert _snapshot(d) == before
