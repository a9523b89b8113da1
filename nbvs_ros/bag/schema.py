"""Message definitions and type hashes as rosbag2 stores them, from the installed share dirs.

``message_definition`` reproduces rosbag2's ``LocalMessageDefinitionSource`` (``ros2msg``): the
top-level ``.msg`` text, then for every transitive dependency (depth first, each package's
dependencies in sorted order, each type once) a newline, 80 ``=``, ``MSG: pkg/Type`` and its
text.  ``type_hash`` reads the RIHS01 hash rosidl generated next to the ``.msg`` file.
"""

from __future__ import annotations

import functools
import json
import os
import re
import sys
from pathlib import Path

from .errors import BagError

SEPARATOR = "=" * 80
#: The field-type pattern of rosbag2 (first token of a line, optional array suffix).
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset(
    {
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
    }
)
_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"
_TYPE_RE = re.compile(rf"^({_NAME})/(?:({_NAME})/)?({_NAME})$")
_MAX_DEPTH = 50


def share_prefixes() -> list[Path]:
    """Install prefixes searched for ``share/<pkg>``: AMENT_PREFIX_PATH, then sys.prefix."""
    out: list[Path] = []
    for part in [*os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep), sys.prefix]:
        if part and Path(part) not in out:
            out.append(Path(part))
    return out


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """``'pkg/msg/Type'`` or ``'pkg/Type'`` -> ``('pkg', 'msg', 'Type')``."""
    m = _TYPE_RE.match(type_name)
    if not m:
        raise BagError(
            None,
            f"type name {type_name!r} is not of the form pkg/msg/Type",
            "use the full ROS 2 type name, e.g. std_msgs/msg/String",
        )
    pkg, kind, name = m.groups()
    return pkg, kind or "msg", name


def full_type_name(type_name: str) -> str:
    """Normalised ``pkg/msg/Type``."""
    return "/".join(split_type_name(type_name))


def interface_file(type_name: str, ext: str) -> Path:
    """``<prefix>/share/<pkg>/<kind>/<Type>.<ext>`` of the first prefix that has it."""
    pkg, kind, name = split_type_name(type_name)
    for prefix in share_prefixes():
        path = prefix / "share" / pkg / kind / f"{name}.{ext}"
        if path.is_file():
            return path
    searched = ", ".join(str(p / "share") for p in share_prefixes())
    raise BagError(
        None,
        f"no {name}.{ext} of {pkg}/{kind} in {searched}",
        f"install the {pkg} interface package or source its setup file",
    )


def _dependencies(text: str, package: str) -> list[str]:
    deps: set[str] = set()
    for m in _FIELD_TYPE.finditer(text):
        typ = m.group(1)
        if typ in _PRIMITIVES:
            continue
        deps.add(typ if "/" in typ else f"{package}/{typ}")
    return sorted(deps)


#: Message types rosidl derives from ``pkg/action/Name.action`` (``pkg/action/Name_<part>``).
ACTION_PARTS = ("FeedbackMessage", "Feedback", "Goal", "Result")


def action_part(type_name: str) -> tuple[str, str] | None:
    """``('Name', 'Feedback')`` for ``pkg/action/Name_Feedback`` (a part of an action), or None."""
    _pkg, kind, name = split_type_name(type_name)
    if kind != "action":
        return None
    for part in ACTION_PARTS:
        if name.endswith(f"_{part}") and len(name) > len(part) + 1:
            return name[: -len(part) - 1], part
    return None


def _action_text(type_name: str, action: str, part: str) -> str:
    """The .msg text of an action's part, as rosidl generates it from the .action file."""
    pkg = split_type_name(type_name)[0]
    if part == "FeedbackMessage":
        return f"unique_identifier_msgs/UUID goal_id\n{pkg}/action/{action}_Feedback feedback\n"
    path = interface_file(f"{pkg}/action/{action}", "action")
    sections = re.split(r"^---[ \t]*$\n?", path.read_text(encoding="utf-8"), flags=re.M)
    if len(sections) != 3:
        raise BagError(path, "is not an action definition (3 sections separated by ---)")
    return sections[("Goal", "Result", "Feedback").index(part)]


@functools.cache
def _msg_text(type_name: str) -> str:
    part = action_part(type_name)
    if part is not None:
        return _action_text(type_name, *part)
    return interface_file(type_name, "msg").read_text(encoding="utf-8")


@functools.cache
def message_definition(type_name: str) -> str:
    """The ``ros2msg`` schema text rosbag2 writes for ``type_name`` (``pkg/msg/Type``)."""
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(None, f"message definition of {type_name} nests too deeply")
        pkg = split_type_name(name)[0]
        text = _msg_text(name)
        out = [text]
        for dep in _dependencies(text, pkg):
            key = full_type_name(dep)
            if key in seen:
                continue
            seen.add(key)
            out.append(f"\n{SEPARATOR}\nMSG: {dep}\n")
            out.append(append(dep, depth - 1))
        return "".join(out)

    return append(type_name, _MAX_DEPTH)


@functools.cache
def type_hash(type_name: str) -> str:
    """``RIHS01_<hex>`` of ``type_name`` from the rosidl type description JSON."""
    full = full_type_name(type_name)
    part = action_part(full)
    # An action's parts are described in the action's own JSON file.
    owner = full if part is None else f"{split_type_name(full)[0]}/action/{part[0]}"
    path = interface_file(owner, "json")
    try:
        entries = json.loads(path.read_text(encoding="utf-8"))["type_hashes"]
        for entry in entries:
            if entry["type_name"] == full:
                return str(entry["hash_string"])
    except (ValueError, KeyError, TypeError) as exc:
        raise BagError(
            path, f"unreadable type description ({exc})", "reinstall the interface package"
        ) from None
    raise BagError(path, f"no type hash for {full}", "reinstall the interface package")
