"""One error base: every exception class of the package derives from ``nbvs_ros.errors.NbvsError``.

The classes are found by an AST scan of every module (no import, so ROS-free and fast): a class
is an exception when one of its bases is a builtin exception or, transitively, another
exception class of the package; it complies when its bases lead to ``NbvsError``.
"""

from __future__ import annotations

import ast
import builtins
import importlib
import pickle
from pathlib import Path

import pytest

from nbvs_ros.bag.errors import BagError
from nbvs_ros.errors import NbvsError

PKG = Path(__file__).resolve().parent.parent / "nbvs_ros"

#: Exception classes that do not derive from NbvsError, each with the reason.
EXEMPT = {
    # a warning category (warnings.warn), not an error that is raised
    "BagWarning",
    # the simulated NI-DAQmx device's copy of NI's error: a multi-line text by design (NI's
    # message and its detail lines), sent as a gRPC status that the real nidaqmx library turns
    # into its own DaqError; it never reaches a user as an nbvs error
    "DaqmxError",
    # control flow inside the simulated device: ends a blocking call when its server stops;
    # caught there, never shown
    "CallAbandoned",
}

BUILTIN_EXCEPTIONS = {
    name
    for name, obj in vars(builtins).items()
    if isinstance(obj, type) and issubclass(obj, BaseException)
}


def _base_name(node: ast.expr) -> str:
    """``ValueError`` -> 'ValueError', ``errors.BagError`` -> 'BagError'."""
    if isinstance(node, ast.Attribute):
        return node.attr
    return node.id if isinstance(node, ast.Name) else ast.unparse(node)


def _package_classes() -> dict[str, list[tuple[str, list[str]]]]:
    """Class name -> [(module path:line, base names)] for every class in the package."""
    out: dict[str, list[tuple[str, list[str]]]] = {}
    for path in sorted(PKG.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ClassDef):
                where = f"{path.relative_to(PKG.parent)}:{node.lineno}"
                out.setdefault(node.name, []).append((where, [_base_name(b) for b in node.bases]))
    return out


def _closure(classes: dict[str, list[tuple[str, list[str]]]], roots: set[str]) -> set[str]:
    """Names of the package classes whose bases lead (transitively) to one of ``roots``."""
    found: set[str] = set()
    changed = True
    while changed:
        changed = False
        for name, defs in classes.items():
            if name not in found and any(set(b) & (roots | found) for _, b in defs):
                found.add(name)
                changed = True
    return found


def test_every_exception_class_derives_from_nbvs_error():
    classes = _package_classes()
    exceptions = _closure(classes, BUILTIN_EXCEPTIONS)
    assert {"AnalysisInputError", "ParameterError", "BagError", "SessionError"} <= exceptions
    compliant = _closure(classes, {"NbvsError"})
    missing = sorted(
        f"{where} {name}"
        for name in exceptions - compliant - EXEMPT - {"NbvsError"}
        for where, _ in classes[name]
    )
    assert not missing, "exception classes not derived from NbvsError:\n" + "\n".join(missing)
    stale = sorted(n for n in EXEMPT if n not in exceptions or n in compliant)
    assert not stale, f"exemptions that are no longer needed: {stale}"


def test_errors_module_imports_nothing():
    """Every layer, core included, may import nbvs_ros.errors: it must not import anything."""
    tree = ast.parse((PKG / "errors.py").read_text())
    imports = [
        ast.unparse(n)
        for n in ast.walk(tree)
        if isinstance(n, (ast.Import, ast.ImportFrom)) and n.module != "__future__"
    ]
    assert imports == []


def test_str_is_one_line_problem_then_fix():
    problem, fix = "tip radius 1 m is outside the AFM range", "pass the radius in metres"
    err = NbvsError(problem, fix)
    assert str(err) == "tip radius 1 m is outside the AFM range; pass the radius in metres"
    assert (err.problem, err.fix) == (problem, fix)
    whole = "a whole message: problem, then fix"
    assert str(NbvsError(whole)) == whole and NbvsError(whole).fix == ""
    back = pickle.loads(pickle.dumps(err))  # errors cross process boundaries (nbvs batch)
    assert str(back) == str(err) and back.fix == err.fix


@pytest.mark.parametrize(
    ("module", "name", "builtin"),
    [
        ("nbvs_ros.core.identification.analysis", "AnalysisInputError", ValueError),
        ("nbvs_ros.io.rig_file", "RigFileError", ValueError),
        ("nbvs_ros.waiting", "WaitTimeout", TimeoutError),
        ("nbvs_ros.stream", "StreamError", RuntimeError),
    ],
)
def test_the_standard_base_is_kept(module, name, builtin):
    """``except ValueError`` (TimeoutError, RuntimeError) still catches the package's errors."""
    cls = getattr(importlib.import_module(module), name)
    err = cls("the problem; the fix")
    assert isinstance(err, NbvsError) and isinstance(err, builtin)
    assert str(err) == "the problem; the fix"


def test_bag_error_keeps_its_parts():
    err = BagError("/tmp/x", "no  metadata\n file", "run `nbvs bag recover /tmp/x`")
    assert str(err) == "/tmp/x: no metadata file; run `nbvs bag recover /tmp/x`"
    assert err.problem == "no metadata file" and err.fix == "run `nbvs bag recover /tmp/x`"
    assert str(BagError(None, "empty")) == "empty"
