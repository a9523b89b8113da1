"""Errors of the bag library: one clear line naming the file, the problem and the fix."""

from __future__ import annotations

from pathlib import Path

from ..errors import NbvsError


class BagError(NbvsError):
    """A bag cannot be written, read or recovered.

    ``str(exc)`` is a single line ``<path>: <problem>[; <fix>]`` fit for ``error: ...`` output;
    ``problem`` and ``fix`` are the two parts (whitespace collapsed), ``path`` the bag.
    """

    def __init__(self, path: str | Path | None, problem: str, fix: str = "") -> None:
        problem = " ".join(problem.split())
        super().__init__(problem if path is None else f"{path}: {problem}", " ".join(fix.split()))
        self.path = None if path is None else Path(path)
        self.problem = problem  # without the path (callers re-raise it for another path)


class BagWarning(UserWarning):
    """A bag was readable only in a degraded way (no metadata.yaml, no footer, bad chunk)."""


def recover_hint(bag_dir: str | Path) -> str:
    """The standard fix for a damaged bag."""
    return f"run `nbvs bag recover {bag_dir}`"
