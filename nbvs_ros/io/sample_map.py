"""A heterogeneous simulated sample: which material sits at each stage position.

The file (YAML or JSON) names a ``background`` material and a list of ``regions``, each a
shape in the stage frame (m) with its own material; where regions overlap the later one
wins::

    background: {name: matrix, prony: {j0_per_pa: 9.11e-6, j_per_pa: [...], tau_s: [...]}}
    regions:
      - {shape: circle, center_m: [0.0, 0.0], radius_m: 6.0e-7, name: inclusion,
         prony: {j0_per_pa: 2.6e-6, j_per_pa: [...], tau_s: [...]}}
      - {shape: rectangle, min_m: [1.0e-6, -2.0e-6], max_m: [2.0e-6, 2.0e-6], prony: {...}}

A material is a Prony creep series J(t) = J0 + sum_i J_i exp(-t/tau_i) (paper Eq. 10; J in
1/Pa, tau in s) with an optional ``name`` (default ``background`` / ``region<i>``, i from
0); materials with the same name must have the same series.  A point on a shape's edge is
inside it (circle: distance <= radius; rectangle: min <= x, y <= max).  Unknown keys, a
shape other than circle / rectangle, non-finite or out-of-range numbers are refused with one
line naming the key (:class:`SampleMapError`, a ValueError).  ROS-free: the sim_plant node
(parameter ``sample_map_file``) and ``nbvs map --sample`` read it.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ..core.model.prony import PronySeries
from ..errors import NbvsError


class SampleMapError(NbvsError, ValueError):
    """A sample map that cannot be used; the message names the key and the fix."""


@dataclass(frozen=True)
class Material:
    """A named material: its Prony creep series (1/Pa, s)."""

    name: str
    prony: PronySeries

    @property
    def instantaneous_modulus_Pa(self) -> float:
        """1/J(0) = 1/(J0 + sum J_i) (Pa)."""
        return 1.0 / self.prony.J_instantaneous_per_Pa

    @property
    def relaxed_modulus_Pa(self) -> float:
        """1/J(inf) = 1/J0 (Pa)."""
        return 1.0 / self.prony.J_relaxed_per_Pa


@dataclass(frozen=True)
class Region:
    """A circle (``center_m``, ``radius_m``) or an axis-aligned rectangle (``min_m``,
    ``max_m``) in the stage frame (m), holding ``material``."""

    shape: str
    material: Material
    center_m: tuple[float, float] = (0.0, 0.0)
    radius_m: float = 0.0
    min_m: tuple[float, float] = (0.0, 0.0)
    max_m: tuple[float, float] = (0.0, 0.0)

    def contains(self, x_m: float, y_m: float) -> bool:
        if self.shape == "circle":
            return math.hypot(x_m - self.center_m[0], y_m - self.center_m[1]) <= self.radius_m
        return self.min_m[0] <= x_m <= self.max_m[0] and self.min_m[1] <= y_m <= self.max_m[1]


@dataclass(frozen=True)
class SampleMap:
    """The background material and the regions over it (later regions win)."""

    background: Material
    regions: tuple[Region, ...] = ()
    source: str = ""

    def material_at(self, x_m: float, y_m: float) -> Material:
        """The material under the tip at stage position (``x_m``, ``y_m``) (m)."""
        for region in reversed(self.regions):
            if region.contains(x_m, y_m):
                return region.material
        return self.background

    @property
    def materials(self) -> dict[str, Material]:
        """Every distinct material by name (background first)."""
        out = {self.background.name: self.background}
        for r in self.regions:
            out.setdefault(r.material.name, r.material)
        return out


#: A material name: a short safe id (it names the class in a map index).
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")
_TOP_KEYS = ("background", "regions")
_MATERIAL_KEYS = ("prony", "name")
_PRONY_KEYS = ("j0_per_pa", "j_per_pa", "tau_s")
_SHAPE_KEYS = {
    "circle": ("shape", "center_m", "radius_m", "prony", "name"),
    "rectangle": ("shape", "min_m", "max_m", "prony", "name"),
}


def _where(source: str) -> str:
    return f"sample map {source}: " if source else "sample map: "


def _keys(d: object, allowed: tuple[str, ...], what: str, source: str) -> dict:
    if not isinstance(d, dict):
        raise SampleMapError(
            f"{_where(source)}{what} must be a mapping with keys {', '.join(allowed)}"
        )
    for k in d:
        if k not in allowed:
            raise SampleMapError(
                f"{_where(source)}unknown key {k!r} in {what}; allowed: {', '.join(allowed)}"
            )
    return d


def _number(v: object, what: str, source: str, positive: bool = False) -> float:
    if isinstance(v, str):  # YAML 1.1 (PyYAML) reads 1e-6 without a dot as a string
        try:
            v = float(v)
        except ValueError:
            pass
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(float(v)):
        raise SampleMapError(f"{_where(source)}{what} = {v!r} must be a finite number")
    if positive and float(v) <= 0:
        raise SampleMapError(f"{_where(source)}{what} = {v!r} must be > 0")
    return float(v)


def _pair(v: object, what: str, source: str) -> tuple[float, float]:
    if not isinstance(v, list | tuple) or len(v) != 2:
        raise SampleMapError(f"{_where(source)}{what} = {v!r} must be a pair [x, y] in m")
    return (_number(v[0], f"{what}[0]", source), _number(v[1], f"{what}[1]", source))


def _material(d: object, what: str, default_name: str, source: str) -> Material:
    d = _keys(d, _MATERIAL_KEYS, what, source)
    if "prony" not in d:
        raise SampleMapError(f"{_where(source)}{what} has no 'prony' key; give its Prony series")
    name = d.get("name", default_name)
    if not isinstance(name, str) or not _NAME.fullmatch(name) or ".." in name:
        raise SampleMapError(
            f"{_where(source)}{what}.name = {name!r} must be a short name (letters, digits, "
            "'.', '_', '-')"
        )
    p = _keys(d["prony"], _PRONY_KEYS, f"{what}.prony", source)
    for k in _PRONY_KEYS:
        if k not in p:
            raise SampleMapError(f"{_where(source)}{what}.prony has no {k!r} key")
    j0 = _number(p["j0_per_pa"], f"{what}.prony.j0_per_pa", source, positive=True)
    lists = {}
    for k in ("j_per_pa", "tau_s"):
        v = p[k]
        if not isinstance(v, list | tuple):
            raise SampleMapError(f"{_where(source)}{what}.prony.{k} must be a list")
        lists[k] = tuple(
            _number(x, f"{what}.prony.{k}[{i}]", source, positive=k == "tau_s")
            for i, x in enumerate(v)
        )
    if len(lists["j_per_pa"]) != len(lists["tau_s"]):
        raise SampleMapError(
            f"{_where(source)}{what}.prony has {len(lists['j_per_pa'])} j_per_pa and "
            f"{len(lists['tau_s'])} tau_s; give one tau per J_i"
        )
    series = PronySeries(j0, lists["j_per_pa"], lists["tau_s"])
    if series.J_instantaneous_per_Pa <= 0:
        raise SampleMapError(
            f"{_where(source)}{what}.prony: J(0) = j0 + sum(j_per_pa) = "
            f"{series.J_instantaneous_per_Pa:g} 1/Pa must be > 0"
        )
    return Material(str(name), series)


def parse_sample_map(data: Any, source: str = "") -> SampleMap:
    """A :class:`SampleMap` from the decoded file (a dict); SampleMapError (one line)."""
    d = _keys(data, _TOP_KEYS, "the top level", source)
    if "background" not in d:
        raise SampleMapError(f"{_where(source)}no 'background' key; give the background material")
    background = _material(d["background"], "background", "background", source)
    raw = d.get("regions", []) or []
    if not isinstance(raw, list):
        raise SampleMapError(f"{_where(source)}regions must be a list of shapes")
    regions = []
    for i, r in enumerate(raw):
        what = f"regions[{i}]"
        shape = r.get("shape") if isinstance(r, dict) else None
        if shape not in _SHAPE_KEYS:
            raise SampleMapError(
                f"{_where(source)}{what}.shape = {shape!r}; use 'circle' or 'rectangle'"
            )
        _keys(r, _SHAPE_KEYS[shape], what, source)
        material = _material(
            {k: r[k] for k in _MATERIAL_KEYS if k in r}, what, f"region{i}", source
        )
        if shape == "circle":
            for k in ("center_m", "radius_m"):
                if k not in r:
                    raise SampleMapError(f"{_where(source)}{what} (circle) has no {k!r} key")
            regions.append(
                Region(
                    "circle",
                    material,
                    center_m=_pair(r["center_m"], f"{what}.center_m", source),
                    radius_m=_number(r["radius_m"], f"{what}.radius_m", source, positive=True),
                )
            )
        else:
            for k in ("min_m", "max_m"):
                if k not in r:
                    raise SampleMapError(f"{_where(source)}{what} (rectangle) has no {k!r} key")
            lo = _pair(r["min_m"], f"{what}.min_m", source)
            hi = _pair(r["max_m"], f"{what}.max_m", source)
            if not (lo[0] < hi[0] and lo[1] < hi[1]):
                raise SampleMapError(
                    f"{_where(source)}{what}: min_m {list(lo)} must be below max_m {list(hi)} "
                    "in x and y"
                )
            regions.append(Region("rectangle", material, min_m=lo, max_m=hi))
    sm = SampleMap(background, tuple(regions), source)
    seen: dict[str, PronySeries] = {}
    for m in [background, *(r.material for r in regions)]:
        if m.name in seen and seen[m.name] != m.prony:
            raise SampleMapError(
                f"{_where(source)}two different materials are named {m.name!r}; rename one"
            )
        seen[m.name] = m.prony
    return sm


def load_sample_map(path: str | Path) -> SampleMap:
    """Read and parse a sample map file (YAML or JSON); SampleMapError (one line)."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise SampleMapError(
            f"cannot read sample map {p} ({exc.strerror or exc}); give an existing file"
        ) from None
    return parse_sample_map_text(text, str(p))


def parse_sample_map_text(text: str, source: str = "") -> SampleMap:
    """Parse YAML (a superset of JSON) text of a sample map; SampleMapError (one line)."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise SampleMapError(f"{_where(source)}not valid YAML/JSON ({first})") from None
    return parse_sample_map(data, source)


def dump_material(m: Material) -> dict:
    """A material as JSON-ready data (names of the file format)."""
    return {
        "name": m.name,
        "prony": {
            "j0_per_pa": m.prony.J0_per_Pa,
            "j_per_pa": list(m.prony.J_per_Pa),
            "tau_s": list(m.prony.tau_s),
        },
        "instantaneous_modulus_Pa": m.instantaneous_modulus_Pa,
        "relaxed_modulus_Pa": m.relaxed_modulus_Pa,
    }


__all__ = [
    "Material",
    "Region",
    "SampleMap",
    "SampleMapError",
    "dump_material",
    "load_sample_map",
    "parse_sample_map",
    "parse_sample_map_text",
]
