"""The layer map holds: imports only point down, and the ROS-free layers stay ROS-free.

Every import statement of every module (module level *and* inside functions) is resolved and
checked against the allowed dependencies of its layer; the rclpy check imports the layers in
a fresh interpreter and looks at ``sys.modules``.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / "nbvs_ros"

#: layer -> layers it may import (besides itself and the package root's ``__version__``).
#: ``cli/commands -> session -> nodes, report -> bag, backends, io -> contract -> core``.
ALLOWED: dict[str, set[str]] = {
    "": set(),  # the package root: only the version
    "errors": set(),  # the error base NbvsError: imports nothing, importable from every layer
    "core": set(),
    "graph": set(),
    "stream": set(),
    "waiting": set(),
    "procs": {"waiting"},
    "ids": set(),
    "msgconv": {"core", "stream", "graph"},
    "session_data": {"core"},
    "io": {"core", "ids"},
    "bag": {"core", "graph", "stream", "session_data", "ids"},
    "backends": {"core", "graph", "stream", "msgconv", "waiting"},
    # the simulated NI-DAQmx device (nbvs sim-daq): a device, not a node; the plant and rig files
    "backends.simdaq": {"core", "io"},
    "report": {"core", "session_data", "ids"},
    "nodes": {
        "core",
        "graph",
        "stream",
        "msgconv",
        "waiting",
        "backends",
        "bag",
        "io",
        "report",
        "session_data",
        "procs",
        "ids",
    },
    "launch": {"graph", "procs"},
    "session": {"core", "graph", "stream", "msgconv", "waiting", "nodes", "ids"},
    "commands": {"*"},
    "cli": {"*"},
}
#: Layers every layer may import (the error base).
EVERYWHERE = {"errors"}
ROS_FREE = (
    "nbvs_ros.errors",
    "nbvs_ros.core",
    "nbvs_ros.bag",
    "nbvs_ros.io",
    "nbvs_ros.report",
    "nbvs_ros.graph",
    "nbvs_ros.stream",
    "nbvs_ros.waiting",
    "nbvs_ros.session_data",
    "nbvs_ros.ids",
    "nbvs_ros.msgconv",
    "nbvs_ros.backends.simdaq",
)

#: sub-packages that form a layer of their own (``nbvs_ros.<a>.<b>`` -> ``"a.b"``).
SUBLAYERS = ("backends.simdaq",)


def _layer(module: str) -> str:
    parts = module.split(".")
    if ".".join(parts[1:3]) in SUBLAYERS:
        return ".".join(parts[1:3])
    return parts[1] if len(parts) > 1 else ""


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module) of every import in ``path`` that targets nbvs_ros."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.startswith("nbvs_ros")]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("nbvs_ros"):
                if target == "nbvs_ros":  # `from .. import x`: x may be a subpackage
                    out += [(node.lineno, f"nbvs_ros.{a.name}") for a in node.names]
                else:
                    out.append((node.lineno, target))
    return out


def test_the_resolver_sees_relative_and_nested_imports(tmp_path):
    """The checker itself: a relative import inside a function is found and resolved."""
    files = sorted(PKG.rglob("*.py"))
    found = {t for f in files for _, t in _imports(f)}
    assert (
        "nbvs_ros.core.identification.analysis" in found
    )  # e.g. lazy `from ..core.identification.analysis import` in bag
    assert "nbvs_ros.nodes.actions" in found  # session -> nodes is a real, allowed edge


def test_imports_only_point_down():
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        src = _layer(_module_name(path))
        if src not in ALLOWED:
            bad.append(f"{path.relative_to(PKG.parent)}: layer {src!r} is not in the layer map")
            continue
        allowed = ALLOWED[src]
        for line, target in _imports(path):
            dst = _layer(target)
            if dst in ("", "__version__", src) or "*" in allowed or dst in allowed | EVERYWHERE:
                continue
            bad.append(f"{path.relative_to(PKG.parent)}:{line}: {src} imports {target}")
    assert not bad, "imports pointing up or sideways:\n" + "\n".join(bad)


#: core's sub-packages in layer order: each may import itself and those before it only.
CORE_ORDER = ("model", "physics", "calibration", "identification", "control")


def _core_sub(module: str) -> str | None:
    parts = module.split(".")
    return parts[2] if len(parts) > 2 and parts[1] == "core" else None


def test_core_is_in_sub_packages_by_concern():
    """Every core module lives in one of the concern sub-packages (no flat modules left)."""
    core = PKG / "core"
    flat = [p.name for p in core.glob("*.py") if p.name != "__init__.py"]
    assert not flat, f"flat core modules (move them into a sub-package): {flat}"
    subs = {p.name for p in core.iterdir() if p.is_dir() and p.name != "__pycache__"}
    assert subs == set(CORE_ORDER), subs


def test_core_sub_packages_import_only_downwards():
    bad = []
    for path in sorted((PKG / "core").rglob("*.py")):
        src = _core_sub(_module_name(path))
        if src is None:
            continue
        allowed = set(CORE_ORDER[: CORE_ORDER.index(src) + 1])
        for line, target in _imports(path):
            dst = _core_sub(target)
            if target.startswith("nbvs_ros.core") and dst not in allowed:
                bad.append(f"{path.relative_to(PKG.parent)}:{line}: core.{src} imports {target}")
    assert not bad, (
        "core imports pointing up (order: " + " < ".join(CORE_ORDER) + "):\n" + ("\n".join(bad))
    )


def test_nothing_below_nodes_imports_nodes():
    for path in sorted(PKG.rglob("*.py")):
        layer = _layer(_module_name(path))
        if layer in ("core", "bag", "backends", "backends.simdaq", "io", "report"):
            assert not [t for _, t in _imports(path) if t.startswith("nbvs_ros.nodes")], path


@pytest.mark.parametrize("module", ROS_FREE)
def test_ros_free_layers_do_not_load_rclpy(module):
    code = (
        "import importlib, json, pkgutil, sys\n"
        f"m = importlib.import_module({module!r})\n"
        "for info in pkgutil.walk_packages(getattr(m, '__path__', []), m.__name__ + '.'):\n"
        "    importlib.import_module(info.name)\n"
        "print(json.dumps(sorted(k for k in sys.modules if k.split('.')[0] in "
        "('rclpy', 'rcl_interfaces', 'rpyutils'))))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


def test_one_version_string():
    """package.xml holds the version; the installed metadata and the package agree with it."""
    import importlib.metadata
    import re

    import nbvs_ros

    xml = (PKG.parent / "package.xml").read_text()
    version = re.search(r"<version>([^<]+)</version>", xml).group(1)
    assert importlib.metadata.version("nbvs_ros") == version == nbvs_ros.__version__
    for path in (PKG.parent / "setup.py", PKG / "__init__.py"):
        assert version not in path.read_text(), f"{path.name} repeats the version literal"


def test_node_registry_is_the_one_list():
    """setup.py's executables, the launcher and the session all come from graph.NODES."""
    import importlib.metadata

    from nbvs_ros import graph

    scripts = {
        ep.name: ep.value
        for ep in importlib.metadata.entry_points(group="console_scripts")
        if ep.value.startswith("nbvs_ros.nodes.")
    }
    assert scripts == {n.name: n.entry_point for n in graph.NODES}
    for path in PKG.rglob("*.py"):
        if path.name == "graph.py":
            continue
        text = path.read_text()
        assert (
            '"compliance_estimator", "recorder"' not in text
            and '("deflection_sensor", "z_piezo_driver")' not in text
        ), f"node list in {path}"


def test_core_and_the_sim_path_do_not_load_nidaqmx():
    """nidaqmx is the optional ``daq`` extra: only talking to a DAQ imports it (lazily)."""
    code = (
        "import importlib, json, pkgutil, sys\n"
        "m = importlib.import_module('nbvs_ros.core')\n"
        "for info in pkgutil.walk_packages(m.__path__, 'nbvs_ros.core.'):\n"
        "    importlib.import_module(info.name)\n"
        "for name in ('nbvs_ros.backends', 'nbvs_ros.backends.rig_link', "
        "'nbvs_ros.backends.hardware.nidaqmx_io', 'nbvs_ros.nodes.sim_plant', "
        "'nbvs_ros.nodes.z_piezo_driver', 'nbvs_ros.nodes.daq_rig', 'nbvs_ros.launch'):\n"
        "    importlib.import_module(name)\n"
        "print(json.dumps(sorted(k for k in sys.modules if k.split('.')[0] == 'nidaqmx')))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


#: Longest core function (lines from ``def`` to its end, its docstring not counted) and module.
MAX_CORE_FUNCTION_LINES = 80
MAX_CORE_MODULE_LINES = 500


def test_core_functions_and_modules_stay_short():
    """A newcomer reads core one screenful at a time: no function over 80 code lines (a longer
    one is split into named steps), no module over 500 lines (split by concern)."""
    long = []
    for path in sorted((PKG / "core").rglob("*.py")):
        text = path.read_text()
        where = path.relative_to(PKG.parent)
        if text.count("\n") > MAX_CORE_MODULE_LINES:
            long.append(f"{where}: {text.count(chr(10))} lines")
        for node in ast.walk(ast.parse(text, str(path))):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            assert node.end_lineno is not None
            n = node.end_lineno - node.lineno + 1
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                assert first.end_lineno is not None
                n -= first.end_lineno - first.lineno + 1  # the docstring
            if n > MAX_CORE_FUNCTION_LINES:
                long.append(f"{where}:{node.lineno}: {node.name}() has {n} lines")
    assert not long, "core too long to read (split into named steps):\n" + "\n".join(long)
