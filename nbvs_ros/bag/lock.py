"""The live-writer signal: an open :class:`~nbvs_ros.bag.writer.BagWriter` holds an exclusive
``flock`` on its ``.mcap`` file for as long as it is open.

The kernel drops the lock when the writer's descriptor is closed, also when the process dies
(SIGKILL, OOM, power loss of the process), so a lock that is held means a live writer, and a
crashed recording can be recovered at once.  :func:`exclusive` is what ``recover`` takes
before touching a bag; :func:`holder` says who holds the lock (``/proc/locks``), for messages.
"""

from __future__ import annotations

import errno
import fcntl
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import BagError

_NO_FLOCK = (errno.ENOLCK, errno.EOPNOTSUPP, errno.EINVAL)  # a file system without flock


def lock_writer(fd: int) -> bool:
    """Take the writer's lock on the open ``.mcap`` descriptor ``fd`` (never blocks).

    False on a file system without ``flock`` support: recording must not fail for that.
    """
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno in _NO_FLOCK:
            return False
        raise
    return True


def holder(path: Path) -> int | None:
    """PID of a process holding a ``flock`` on ``path`` (from ``/proc/locks``), if known."""
    try:
        st = os.stat(path)
        with open("/proc/locks", encoding="ascii") as f:
            lines = f.read().splitlines()
    except OSError:
        return None
    want = (os.major(st.st_dev), os.minor(st.st_dev), st.st_ino)
    for line in lines:
        parts = line.split()
        if len(parts) < 6 or parts[1] == "->" or parts[1] != "FLOCK":
            continue
        try:
            major, minor, ino = parts[5].split(":")
            if (int(major, 16), int(minor, 16), int(ino)) == want:
                return int(parts[4])
        except ValueError:
            continue
    return None


def being_recorded(path: Path) -> int | None:
    """0 or the writer's PID if a live writer holds ``path``; None if it is free."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
            return holder(path) or 0
        return None
    finally:
        os.close(fd)
    return None


@contextmanager
def exclusive(path: Path, bag_dir: Path) -> Iterator[None]:
    """Hold ``path`` exclusively (no writer may have it open); BagError if one does.

    Without flock support no writer can hold the lock either: then nothing is checked.
    """
    fd = os.open(path, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno in _NO_FLOCK:
                yield
                return
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise
            pid = holder(path)
            who = f"PID {pid}" if pid else "another process"
            raise BagError(
                bag_dir,
                f"bag is being recorded by {who} (it holds {path.name} open)",
                "stop the recorder or wait for the session to end, then run "
                f"`nbvs bag recover {bag_dir}` if it is still incomplete",
            ) from None
        yield
    finally:
        os.close(fd)
