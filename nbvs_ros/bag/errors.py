"""Errors of the bag library: one clear line naming the file, the problem and the fix."""

from __future__ import annotations

from pathlib import Path


class BagError(Exception):
    """A bag cannot be written, read or recovered.

    ``str(exc)`` is a single line ``<path>: <problem>[; <fix>]`` fit for ``error: ...`` output.
    """

    def __init__(self, path: str | Path | None, problem: str, fix: str = "") -> None:
        self.path = None if path is None else Path(path)
        self.problem = " ".join(problem.split())
        self.fix = " ".join(fix.split())
        text = self.problem if path is None else f"{path}: {self.problem}"
        if self.fix:
            text += f"; {self.fix}"
        super().__init__(text)


class BagWarning(UserWarning):
    """A bag was readable only in a degraded way (no metadata.yaml, no footer, bad chunk)."""


def recover_hint(bag_dir: str | Path) -> str:
    """The standard fix for a damaged bag."""
    return f"run `nbvs bag recover {bag_dir}`"
