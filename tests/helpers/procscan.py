"""Live (non-zombie) processes whose environment holds ``NAME=value``: the orphan checks."""

from __future__ import annotations

import os
from pathlib import Path


def processes_with_env(name: str, value: str) -> dict[int, str]:
    """{pid: command line} of live processes (other than this one) with ``name=value`` set."""
    want = f"{name}={value}".encode()
    found: dict[int, str] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            env = (entry / "environ").read_bytes().split(b"\0")
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, IndexError):
            continue
        if want in env and state != "Z":
            found[int(entry.name)] = cmd
    return found
