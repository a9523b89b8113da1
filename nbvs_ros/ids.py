"""Identifiers that may end up in file names: one validator, one confinement check.

Session ids name bag and report directories, run and trajectory ids travel in messages and
into log lines and bags.  Every id that enters the system (a CLI flag, a session event, a
goal or request field, a bag's contents) goes through :func:`check_id`: a safe pattern of
letters, digits, ``.``, ``_`` and ``-`` that starts with a letter or digit, at most
:data:`MAX_ID_LEN` characters, and no ``..``.  Such an id is a single path component that can
never climb out of its directory.  Output paths built from ids are checked once more with
:func:`confined` (resolved, then required to stay inside their root).  ROS-free.
"""

from __future__ import annotations

import re
from pathlib import Path

from .errors import NbvsError

#: Longest id accepted (a run id is its session id plus a short suffix such as ``-it12-soft``).
MAX_ID_LEN = 128
#: Longest session id: room for the run-id suffixes the learner appends.
MAX_SESSION_ID_LEN = 100
ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")  # used with fullmatch
ALLOWED = "letters, digits, '.', '_' and '-', starting with a letter or digit, no '..'"


class InvalidIdError(NbvsError, ValueError):
    """An id that is not safe as a file name; the message names it and what is allowed."""


def id_problem(value: object, max_len: int = MAX_ID_LEN) -> str | None:
    """None if ``value`` is a safe id, else why not (a short phrase)."""
    if not isinstance(value, str):
        return f"is a {type(value).__name__}, not a string"
    if not value:
        return "is empty"
    if len(value) > max_len:
        return f"is {len(value)} characters long (at most {max_len})"
    if ".." in value:
        return "contains '..'"
    if not ID_PATTERN.fullmatch(value):
        return "contains characters other than " + ALLOWED.split(", starting")[0]
    return None


def check_id(value: object, what: str, max_len: int = MAX_ID_LEN) -> str:
    """Return ``value`` if it is a safe id, else raise :class:`InvalidIdError` (one line)."""
    problem = id_problem(value, max_len)
    if problem is not None:
        shown = repr(value)
        if len(shown) > 80:
            shown = shown[:77] + "..."
        raise InvalidIdError(f"{what} {shown} {problem}; use 1-{max_len} characters: {ALLOWED}")
    return value  # type: ignore[return-value]  # checked to be a str above


def check_session_id(value: object, what: str = "session id") -> str:
    """:func:`check_id` with the session-id length limit."""
    return check_id(value, what, MAX_SESSION_ID_LEN)


def sanitize_id(text: str, fallback: str = "session") -> str:
    """A safe id made from ``text`` (unsafe characters become ``_``); ``fallback`` if none."""
    out = re.sub(r"[^A-Za-z0-9._-]", "_", text).replace("..", "_")
    out = out.lstrip("._-")[:MAX_SESSION_ID_LEN]
    return out if id_problem(out) is None else fallback


def confined(root: str | Path, *parts: str) -> Path:
    """``root / parts...``, refused (InvalidIdError) unless it resolves to inside ``root``."""
    base = Path(root).resolve()
    path = base.joinpath(*parts).resolve()
    if path != base and base not in path.parents:
        raise InvalidIdError(
            f"output path {Path(root).joinpath(*parts)} leaves {base}; "
            "use a plain name without '/' or '..'"
        )
    return path
