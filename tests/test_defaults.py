"""Node parameter defaults come from config dataclasses only (CONTRIBUTING), and the shipped
``config/<node>.yaml`` files hold those same values.

Two checks, independent of each other:

* the source of every node module (read with ``ast``, not imported): the default of each
  ``Param(...)`` row is an expression naming a dataclass field (``_RD.bag_root``,
  ``default.kind``), never a literal (``5.0``, ``"bags"``, ``2 * 1024 * 1024``, ``-1.0``) -
  ``field_param`` rows take theirs from the core dataclass by construction;
* every key of every shipped parameter file equals the declared default of that node's
  ``PARAMS`` (rcl's YAML rules: ``5e-10`` is a double there, a string for PyYAML).
"""

from __future__ import annotations

import ast
import importlib
import math
from pathlib import Path
from typing import Any

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
NODES = ROOT / "nbvs_ros" / "nodes"
CONFIG = ROOT / "config"

#: Nodes another helper's branch is rewriting (their literals move to config dataclasses
#: there); the lead removes these marks after merging those branches.
ELSEWHERE: dict[str, str] = {}


def _param_modules() -> list[str]:
    return sorted(f.stem for f in NODES.glob("*.py") if "Param(" in f.read_text(encoding="utf-8"))


def _marked(names: list[str]) -> list[Any]:
    return [
        pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=ELSEWHERE[n]))
        if n in ELSEWHERE
        else n
        for n in names
    ]


def is_literal(expr: ast.expr) -> bool:
    """True for an expression of constants only (``1.0``, ``-1``, ``2 * 1024``, ``[0.0]``,
    ``"a" + "b"``): it names no variable, attribute or call, so its value is written here."""
    return not any(
        isinstance(n, ast.Name | ast.Attribute | ast.Call | ast.Subscript) for n in ast.walk(expr)
    )


def literal_defaults(source: str) -> list[str]:
    """``"<line>: <param name> = <default source>"`` for each ``Param(...)`` with a literal
    default (positional argument 2 or ``default=``)."""
    found = []
    for call in ast.walk(ast.parse(source)):
        if not (isinstance(call, ast.Call) and getattr(call.func, "id", None) == "Param"):
            continue
        default = call.args[1] if len(call.args) > 1 else None
        for kw in call.keywords:
            if kw.arg == "default":
                default = kw.value
        if default is None or not is_literal(default):
            continue
        name = ast.unparse(call.args[0]) if call.args else "?"
        found.append(f"{call.lineno}: {name} = {ast.unparse(default)}")
    return found


def test_the_literal_check_sees_literals_and_passes_field_references():
    src = (
        "A = (Param('a', 5.0, 'x'), Param('b', -1, 'y'), Param('c', 2 * 1024, 'z'),\n"
        "     Param('d', [0.0, 1.0], 'w'), Param('e', default='s', description='v'),\n"
        "     Param('f', _D.f, 'ok'), Param('g', default.kind, 'ok'), Param('h', f(), 'ok'))\n"
    )
    assert [line.split(": ")[1] for line in literal_defaults(src)] == [
        "'a' = 5.0",
        "'b' = -1",
        "'c' = 2 * 1024",
        "'d' = [0.0, 1.0]",
        "'e' = 's'",
    ]


@pytest.mark.parametrize("module", _marked(_param_modules()))
def test_no_node_declares_a_literal_default(module):
    source = (NODES / f"{module}.py").read_text(encoding="utf-8")
    found = literal_defaults(source)
    assert not found, (
        f"nbvs_ros/nodes/{module}.py declares literal defaults (put them in a config "
        f"dataclass, e.g. nbvs_ros/nodes/defaults.py): {found}"
    )


def _rcl_yaml(text: str) -> Any:
    """YAML as rcl reads a parameter file: a plain scalar like ``5e-10`` is a double."""

    class Loader(yaml.SafeLoader):
        pass

    def number_or_str(loader: yaml.SafeLoader, node: yaml.ScalarNode) -> Any:
        value = loader.construct_scalar(node)
        if node.style is None:  # plain (unquoted) scalar
            try:
                return float(value)
            except ValueError:
                pass
        return value

    Loader.add_constructor("tag:yaml.org,2002:str", number_or_str)
    return yaml.load(text, Loader=Loader)  # noqa: S506 - a SafeLoader subclass


def _shipped() -> list[str]:
    return sorted(f.stem for f in CONFIG.glob("*.yaml"))


def _same(shipped: Any, default: Any) -> bool:
    if isinstance(default, bool) or isinstance(shipped, bool):
        return shipped is default
    if isinstance(default, int | float) and isinstance(shipped, int | float):
        return math.isclose(float(shipped), float(default), rel_tol=1e-12, abs_tol=0.0)
    if isinstance(default, list) and isinstance(shipped, list):
        return len(default) == len(shipped) and all(map(_same, shipped, default))
    return shipped == default


def test_the_rcl_yaml_reading_is_rcl_s():
    doc = _rcl_yaml("a: 5e-10\nb: '5e-10'\nc: white_noise\nd: 3\ne: false\nf: [1e-3, 2]\n")
    assert {k: doc[k] for k in "abcde"} == {
        "a": 5e-10,
        "b": "5e-10",
        "c": "white_noise",
        "d": 3,
        "e": False,
    }
    assert doc["f"] == [1e-3, 2]


@pytest.mark.parametrize("node", _shipped())
def test_shipped_parameter_files_hold_the_declared_defaults(node):
    pytest.importorskip("rclpy")
    doc = _rcl_yaml((CONFIG / f"{node}.yaml").read_text(encoding="utf-8"))
    shipped = doc[node]["ros__parameters"]
    module = importlib.import_module(f"nbvs_ros.nodes.{node}")
    declared = {p.name: p.default for p in module.PARAMS}
    unknown = sorted(set(shipped) - set(declared))
    assert not unknown, f"config/{node}.yaml sets undeclared parameters {unknown}"
    differ = {k: (v, declared[k]) for k, v in shipped.items() if not _same(v, declared[k])}
    assert not differ, f"config/{node}.yaml (shipped, declared default): {differ}"
