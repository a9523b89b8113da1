"""The documentation describes the package as it is.

``docs/architecture.md`` is the one layout description: every sub-package and module of
``nbvs_ros`` is named there, and every path or dotted name that README.md, CONTRIBUTING.md
or a page under docs/ gives (``nbvs_ros/...``, ``nbvs_ros.x.y``, ``tests/...``,
``scripts/...``, ``config/...``) exists.  Renaming or moving a module therefore fails here
until the pages follow.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "nbvs_ros"
ARCHITECTURE = REPO / "docs" / "architecture.md"
PAGES = sorted([REPO / "README.md", REPO / "CONTRIBUTING.md", *(REPO / "docs").glob("*.md")])

#: Generated or packaging-only files that a layout description need not name.
NOT_LAYOUT = {"__init__", "__main__", "_version"}

PATH_RE = re.compile(r"(?<![\w/.-])((?:nbvs_ros|tests|scripts|config)/[\w./*-]*[\w/*])")
DOTTED_RE = re.compile(r"(?<![\w/.])(nbvs_ros(?:\.\w+)+)")


def package_modules() -> list[Path]:
    """Every module file of the package, relative to nbvs_ros/ (generated code excluded)."""
    return sorted(
        p.relative_to(PACKAGE)
        for p in PACKAGE.rglob("*.py")
        if p.stem not in NOT_LAYOUT and "__pycache__" not in p.parts
    )


def package_dirs() -> list[Path]:
    return sorted(
        p.parent.relative_to(PACKAGE)
        for p in PACKAGE.rglob("__init__.py")
        if p.parent != PACKAGE and "__pycache__" not in p.parts
    )


def test_every_sub_package_is_described_in_the_architecture_page():
    text = ARCHITECTURE.read_text()
    missing = [f"{d.as_posix()}/" for d in package_dirs() if f"{d.as_posix()}/" not in text]
    assert not missing, f"docs/architecture.md does not describe: {missing}"


def test_every_module_is_named_in_the_architecture_page():
    """By file name, as a word (``analysis``, ``sim_plant``), somewhere on the page."""
    text = ARCHITECTURE.read_text()
    missing = [
        m.as_posix() for m in package_modules() if not re.search(rf"\b{re.escape(m.stem)}\b", text)
    ]
    assert not missing, f"docs/architecture.md names no module: {missing}"


def _top_level(body: list[ast.stmt]) -> list[ast.stmt]:
    """The statements of a module body, with those inside if/try/with blocks."""
    out: list[ast.stmt] = []
    for node in body:
        out.append(node)
        for field in ("body", "orelse", "finalbody", "handlers"):
            inner = getattr(node, field, None)
            if isinstance(node, (ast.If, ast.Try, ast.With, ast.ExceptHandler)) and inner:
                out.extend(_top_level(inner))
    return out


def _defines(module: Path, name: str) -> bool:
    """Whether the module file defines or imports ``name`` at its top level."""
    for node in _top_level(ast.parse(module.read_text()).body):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            if node.name == name:
                return True
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if any(isinstance(t, ast.Name) and t.id == name for t in targets):
                return True
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            if any((a.asname or a.name.split(".")[0]) == name for a in node.names):
                return True
    return False


def resolve_dotted(name: str) -> bool:
    """``nbvs_ros.a.b`` names a package, a module, or a top-level name of a module."""
    parts = name.split(".")[1:]
    base = PACKAGE
    for i, part in enumerate(parts):
        if (base / part).is_dir():
            base = base / part
            continue
        if (base / f"{part}.py").is_file():
            rest = parts[i + 1 :]
            return not rest or (len(rest) <= 2 and _defines(base / f"{part}.py", rest[0]))
        init = base / "__init__.py"
        return len(parts) - i <= 2 and init.is_file() and _defines(init, part)
    return True


def named_paths() -> list[tuple[str, str]]:
    out = []
    for page in PAGES:
        text = page.read_text()
        for m in PATH_RE.finditer(text):
            out.append((page.relative_to(REPO).as_posix(), m.group(1).rstrip(".")))
    return out


def named_dotted() -> list[tuple[str, str]]:
    out = []
    for page in PAGES:
        for m in DOTTED_RE.finditer(page.read_text()):
            out.append((page.relative_to(REPO).as_posix(), m.group(1)))
    return out


def path_exists(path: str) -> bool:
    if any(ch in path for ch in "*<>{}"):  # a pattern, not a path
        return True
    p = REPO / path
    return p.exists() or Path(str(p).split("::", 1)[0]).exists()


def test_pages_name_paths_that_exist():
    assert named_paths(), "the path pattern found nothing: the test would pass vacuously"
    missing = [f"{page}: {path}" for page, path in named_paths() if not path_exists(path)]
    assert not missing, "pages name paths that do not exist:\n" + "\n".join(missing)


def test_pages_name_modules_that_exist():
    assert named_dotted(), "the dotted-name pattern found nothing"
    missing = [f"{page}: {name}" for page, name in named_dotted() if not resolve_dotted(name)]
    assert not missing, "pages name modules or names that do not exist:\n" + "\n".join(missing)


@pytest.mark.parametrize(
    ("name", "exists"),
    [
        ("nbvs_ros.core", True),
        ("nbvs_ros.core.model.rig", True),
        ("nbvs_ros.core.model.rig.Tip", True),
        ("nbvs_ros.core.model.nothing_here", False),
        ("nbvs_ros.core.model.rig.NoSuchName", False),
        ("nbvs_ros.commands.graph", False),  # split into launch/demo/measure/calibrate
    ],
)
def test_the_resolver_tells_real_names_from_stale_ones(name, exists):
    assert resolve_dotted(name) is exists
