"""Checks of an output folder a command is told to write (``--export-csv``, ``--out``).

A lab user's folder may hold another sample's results under the same fixed file names, so
existing files of those names are refused unless the user passes ``--force``; other files in
the folder are left alone.  The folder itself is created by the writer when missing.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path


def output_folder_problem(
    flag: str, folder: Path, files: Sequence[str], force: bool, what: str
) -> str | None:
    """Why ``flag folder`` cannot take ``files`` (one line naming the fix), else None.

    Parameters
    ----------
    flag
        The command-line flag the folder came from (``--out``), as the message names it.
    folder
        The folder; it may not exist yet (its nearest existing ancestor must be a writable
        folder then).
    files
        The file names the command writes into ``folder``.
    force
        Whether existing ``files`` may be overwritten.
    what
        What is written, for the message (``CSV files``, ``the results``).
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        return f"{flag} {folder} is a file, not a folder: pass a folder path (it is created)"
    if folder.is_dir():
        there = [n for n in files if (folder / n).exists()]
        if there and not force:
            return (
                f"{flag} {folder} already holds {', '.join(there)}: pass --force to "
                "overwrite them, or another folder"
            )
    anc = folder
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    where = f"cannot write {what} to {folder}"
    if not anc.is_dir():
        return f"{where}: {anc} is a file, not a folder: pass a folder path that can be created"
    if not os.access(anc, os.W_OK | os.X_OK):
        return f"{where}: {anc} is not writable: pass a folder you can write"
    return None
