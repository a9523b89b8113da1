"""Rig description files: one YAML file describing a simulated rig, without ROS.

A rig description sets what ``sim_plant`` simulates (z dynamics, piezo hysteresis, hard
reference, cantilever, photodiode noise, sample material, indenter) and, because the
simulated lab knows its own lever and tip, the matching calibration of
``deflection_sensor`` and indenter of ``compliance_estimator``.  An optional
``calibration:`` section says what the lab *believes* instead (to simulate a
miscalibration); ``cantilever.resonance_Hz`` / ``quality_factor``, ``environment.temperature_K``
and an ``approach:`` section (``start_gap_m``: the tip that far above the surface at 0 V;
``hamaker_constant_J``) set the free lever of sim_plant's ``/nbvs/rig/acquire``; an optional
``drive:`` section sets the drive limits of ``z_piezo_driver``
and the static hold range of ``miic_learner`` for a rig that needs other voltages.  Every
section is optional; a section left out keeps the values of the params files (the paper's
rig by default).  See ``config/rigs/example_rig.yaml`` and ``config/rigs/README.md``.

:func:`load_rig_file` returns a :class:`RigDescription`: the normalised description (SI
floats, canonical keys) and the per-node parameter overrides for
:func:`nbvs_ros.launch.start_graph`.  Every problem - a missing file, bad YAML, a key the
simulator does not know (named with its key path and the keys known there), a wrong type, a
NaN, a value out of range, lists of unequal length - is a :class:`RigFileError` with one line
naming the file, the key path and the fix.

Numbers: YAML 1.1 (PyYAML) reads ``1e-8`` (no dot) as text; such text is accepted when it is
a number.  ``true``/``false`` are never numbers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import yaml

from ..core.model.indenter import INDENTERS, Indenter
from ..core.model.prony import PronySeries
from ..core.model.rig import Calibration
from ..core.physics.hysteresis import HysteresisParams
from ..core.physics.plant import PlantConfig
from ..core.physics.zdynamics import ZDynamics, ZMode
from ..errors import NbvsError

__all__ = ["FIELDS", "RigDescription", "RigFileError", "load_rig_file", "parse_rig"]


class RigFileError(NbvsError, ValueError):
    """A bad rig description file (one-line message naming file, key path and fix)."""


@dataclass(frozen=True)
class Field:
    """One leaf of the schema: unit, closed range [lo, hi] (``lo_open``: (lo, hi]), meaning.

    ``kind``: 'float', 'floats' (a list of floats) or 'choice' (one of ``choices``).
    """

    unit: str
    lo: float
    hi: float
    meaning: str
    kind: str = "float"
    lo_open: bool = False
    choices: tuple[str, ...] = ()

    def allowed(self) -> str:
        if self.kind == "choice":
            return "one of " + ", ".join(self.choices)
        rng = f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}]"
        unit = f" {self.unit}" if self.unit else ""
        return (f"a list of numbers in {rng}" if self.kind == "floats" else rng) + unit


_MODE = {
    "frequency_Hz": Field("Hz", 0.0, 1e9, "natural frequency f_i", lo_open=True),
    "damping_ratio": Field("", 0.0, 9.99, "damping ratio zeta_i", lo_open=True),
    "weight": Field("", 0.0, 1e6, "relative weight g_i (normalised to sum 1)"),
}

#: The schema: section -> key -> Field (or a nested mapping; ``modes`` is a list of _MODE).
FIELDS: dict[str, dict[str, Any]] = {
    "name": {},  # free text (a label of the rig), the only non-section key
    "z_dynamics": {
        "dc_gain_m_per_V": Field(
            "m/V", 0.0, 1e-3, "piezo travel per hysteresis-output volt", lo_open=True
        ),
        "modes": _MODE,
    },
    "hysteresis": {
        "thresholds_V": Field(
            "V", 0.0, 1e4, "Prandtl-Ishlinskii play thresholds r_j (increasing)", "floats"
        ),
        "weights": Field("", 0.0, 1e3, "PI weights w_j, one per threshold", "floats"),
    },
    "hard_reference": {
        "stiffness_N_per_m": Field(
            "N/m", 0.0, 1e12, "contact stiffness k_h in series with the lever; 0 = rigid"
        ),
    },
    "cantilever": {
        "spring_constant_N_per_m": Field("N/m", 1e-4, 1e3, "true lever stiffness K_t"),
        "sensitivity_m_per_V": Field("m/V", 1e-12, 1e-3, "true photodiode sensitivity C_t"),
        "resonance_Hz": Field("Hz", 1.0, 1e8, "first flexural resonance f0 (thermal motion)"),
        "quality_factor": Field("", 0.01, 1e6, "quality factor Q of the first mode"),
    },
    "environment": {
        "temperature_K": Field("K", 0.0, 1e4, "temperature of the lever", lo_open=True),
    },
    "approach": {
        "start_gap_m": Field("m", 0.0, 1e-3, "tip height above the surface at 0 V, stage z 0"),
        "hamaker_constant_J": Field("J", 0.0, 1e-17, "Hamaker constant; 0 = no vdW pull"),
    },
    "noise": {"photodiode_V_rms": Field("V", 0.0, 1.0, "white photodiode noise (rms)")},
    "sample": {
        "prony": {
            "J0_per_Pa": Field("1/Pa", 1e-15, 1.0, "relaxed creep compliance J0"),
            "J_per_Pa": Field("1/Pa", -1.0, 1.0, "Prony amplitudes J_i", "floats"),
            "tau_s": Field("s", 0.0, 1e6, "retardation times tau_i", "floats", lo_open=True),
        },
        "poisson_ratio": Field("", -0.99, 0.5, "sample Poisson ratio nu"),
    },
    "indenter": {
        "kind": Field("", 0, 0, "contact geometry", "choice", choices=INDENTERS),
        "tip_radius_m": Field("m", 1e-10, 1e-3, "paraboloid tip radius R"),
        "half_angle_deg": Field("deg", 0.1, 89.9, "cone half-angle"),
        "punch_radius_m": Field("m", 1e-10, 1e-3, "flat punch radius a"),
    },
    "calibration": {
        "spring_constant_N_per_m": Field("N/m", 1e-4, 1e3, "K_t the lab believes"),
        "sensitivity_m_per_V": Field("m/V", 1e-12, 1e-3, "C_t the lab believes"),
        "tip_radius_m": Field("m", 1e-10, 1e-3, "tip radius the lab believes"),
        "half_angle_deg": Field("deg", 0.1, 89.9, "cone half-angle the lab believes"),
        "punch_radius_m": Field("m", 1e-10, 1e-3, "punch radius the lab believes"),
        "poisson_ratio": Field("", -0.99, 0.5, "Poisson ratio the lab assumes"),
    },
    "drive": {
        "v_min_V": Field("V", -1000.0, 1000.0, "lowest drive voltage (z_piezo_driver)"),
        "v_max_V": Field("V", -1000.0, 1000.0, "highest drive voltage (z_piezo_driver)"),
        "max_slew_V_per_s": Field("V/s", 1.0, 1e12, "largest drive slew (z_piezo_driver)"),
        "hold_max_V": Field("V", 0.1, 1000.0, "top of the static hold staircase (miic)"),
    },
}

#: Keys a section needs once it is given (the others keep the params files' values).
_REQUIRED = {
    ("z_dynamics", "modes", "*"): ("frequency_Hz", "damping_ratio", "weight"),
    ("hysteresis",): ("thresholds_V", "weights"),
    ("sample", "prony"): ("J0_per_Pa", "J_per_Pa", "tau_s"),
    ("indenter",): ("kind",),
}


@dataclass(frozen=True)
class RigDescription:
    """A loaded rig description.

    description: the normalised file (canonical keys, SI floats; sections not given absent).
    overrides: ``{node: {ros_parameter: value}}`` for :func:`nbvs_ros.launch.start_graph`.
    plant: the :class:`~nbvs_ros.core.physics.plant.PlantConfig` it describes (the paper's rig for
    the sections not given).
    """

    path: str
    description: dict[str, Any]
    overrides: dict[str, dict[str, Any]]
    plant: PlantConfig


def load_rig_file(path: str | Path) -> RigDescription:
    """Read and check the rig description ``path``; :class:`RigFileError` on any problem."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RigFileError(
            f"rig file {p} does not exist; pass the path of a rig description "
            "(see config/rigs/example_rig.yaml)"
        ) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RigFileError(f"rig file {p} cannot be read ({exc}); pass a UTF-8 YAML file") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise RigFileError(f"rig file {p} is not valid YAML{where}: {problem}; fix it") from None
    return parse_rig(doc, str(p))


def parse_rig(doc: Any, source: str = "<rig>") -> RigDescription:
    """:func:`load_rig_file` on an already parsed YAML document (``source`` names it)."""
    if doc is None:
        doc = {}
    if not isinstance(doc, dict):
        raise RigFileError(
            f"rig file {source}: the top level must be a mapping of sections "
            f"({', '.join(FIELDS)}), got {_typename(doc)}"
        )
    desc = _walk(doc, FIELDS, (), source)
    plant = _plant(desc, source)
    return RigDescription(source, desc, _overrides(desc), plant)


# ----------------------------------------------------------------------------- parsing
def _walk(node: Any, schema: Mapping[str, Any], path: tuple[str, ...], src: str) -> dict:
    if not isinstance(node, dict):
        raise _err(src, path, f"expected a mapping with keys {', '.join(schema)}, "
                   f"got {_typename(node)}")  # fmt: skip
    out: dict[str, Any] = {}
    for key, value in node.items():
        if not isinstance(key, str) or key not in schema:
            raise _err(
                src,
                (*path, str(key)),
                "unknown key (the simulator does not know it); known keys "
                f"{'here' if path else 'at the top level'}: {', '.join(schema)}",
            )
        sub = schema[key]
        where = (*path, key)
        if key == "name" and not path:
            if not isinstance(value, str):
                raise _err(src, where, f"expected text, got {_typename(value)}")
            out[key] = value
        elif key == "modes":
            out[key] = _modes(value, where, src)
        elif isinstance(sub, Field):
            out[key] = _leaf(value, sub, where, src)
        else:
            out[key] = _walk(value, sub, where, src)
    need = _REQUIRED.get(path, ())
    missing = [k for k in need if k not in out]
    if missing:
        raise _err(
            src, path, f"missing {', '.join(missing)} (this section needs {', '.join(need)})"
        )
    return out


def _modes(value: Any, path: tuple[str, ...], src: str) -> list[dict]:
    if not isinstance(value, list) or not value:
        raise _err(src, path, "expected a non-empty list of {frequency_Hz, damping_ratio, weight}")
    modes = []
    for i, m in enumerate(value):
        where = (*path[:-1], f"{path[-1]}[{i}]")
        modes.append(_walk_mode(m, where, src))
    return modes


def _walk_mode(m: Any, where: tuple[str, ...], src: str) -> dict:
    out = _walk(m, _MODE, where, src)
    need = _REQUIRED[("z_dynamics", "modes", "*")]
    missing = [k for k in need if k not in out]
    if missing:
        raise _err(src, where, f"missing {', '.join(missing)} (each mode needs {', '.join(need)})")
    return out


def _leaf(value: Any, f: Field, path: tuple[str, ...], src: str) -> Any:
    if f.kind == "choice":
        if value not in f.choices:
            raise _err(src, path, f"{value!r} is not {f.allowed()}")
        return value
    if f.kind == "floats":
        if not isinstance(value, list) or not value:
            raise _err(src, path, f"expected {f.allowed()}, got {_typename(value)}")
        return [_number(v, f, (*path[:-1], f"{path[-1]}[{i}]"), src) for i, v in enumerate(value)]
    return _number(value, f, path, src)


def _number(value: Any, f: Field, path: tuple[str, ...], src: str) -> float:
    x: float | None = None
    if isinstance(value, int | float) and not isinstance(value, bool):
        x = float(value)
    elif isinstance(value, str):
        try:
            x = float(value)
        except ValueError:
            x = None
    if x is None:
        raise _err(src, path, f"expected a number ({f.allowed()}), got {_typename(value)}")
    if not math.isfinite(x):
        raise _err(src, path, f"{value!r} is not finite; give a number in {f.allowed()}")
    if x < f.lo or x > f.hi or (f.lo_open and x == f.lo):
        raise _err(src, path, f"{x:g} is out of range; allowed {f.allowed()} ({f.meaning})")
    return x


def _typename(v: Any) -> str:
    if v is None:
        return "nothing (null)"
    if isinstance(v, bool):
        return f"a boolean ({str(v).lower()})"
    if isinstance(v, str):  # cut: a wrong file (e.g. /etc/passwd) must not be echoed whole
        return f"text {v[:60]!r}" + ("..." if len(v) > 60 else "")
    if isinstance(v, dict):
        return "a mapping"
    if isinstance(v, list):
        return "a list"
    return type(v).__name__


def _err(src: str, path: tuple[str, ...], what: str) -> RigFileError:
    key = ".".join(path) if path else "(top level)"
    return RigFileError(f"rig file {src}: {key}: {what}")


# -------------------------------------------------------------------- core cross-checks
def _plant(d: dict, src: str) -> PlantConfig:
    """The PlantConfig of the description (core dataclasses check the cross-field rules)."""
    base = PlantConfig()
    kw: dict[str, Any] = {}
    section = ""
    try:
        section = "z_dynamics"
        if "z_dynamics" in d:
            z = d["z_dynamics"]
            zd = base.z_dynamics
            modes = (
                tuple(ZMode(m["weight"], m["frequency_Hz"], m["damping_ratio"]) for m in z["modes"])
                if "modes" in z
                else zd.modes
            )
            kw["z_dynamics"] = ZDynamics(z.get("dc_gain_m_per_V", zd.dc_gain_m_per_V), modes)
        section = "hysteresis"
        if "hysteresis" in d:
            h = d["hysteresis"]
            kw["hysteresis"] = HysteresisParams(tuple(h["thresholds_V"]), tuple(h["weights"]))
        section = "hard_reference"
        k_h = d.get("hard_reference", {}).get("stiffness_N_per_m", 0.0)
        kw["hard_reference_stiffness_N_per_m"] = k_h if k_h > 0 else math.inf
        section = "cantilever"
        c = d.get("cantilever", {})
        kw["calibration"] = Calibration(
            c.get("spring_constant_N_per_m", base.calibration.spring_constant_N_per_m),
            c.get("sensitivity_m_per_V", base.calibration.sensitivity_m_per_V),
        )
        section = "approach"
        if "start_gap_m" in d.get("approach", {}):
            kw["surface_position_m"] = d["approach"]["start_gap_m"]
        section = "noise"
        if "photodiode_V_rms" in d.get("noise", {}):
            kw["noise_V_rms"] = d["noise"]["photodiode_V_rms"]
        section = "sample.prony"
        s = d.get("sample", {})
        if "prony" in s:
            pr = s["prony"]
            kw["prony"] = PronySeries(pr["J0_per_Pa"], tuple(pr["J_per_Pa"]), tuple(pr["tau_s"]))
        section = "indenter"
        kw["tip"] = _indenter(base.tip, d.get("indenter", {}), s.get("poisson_ratio"))
        section = "calibration"
        cal = d.get("calibration", {})
        _indenter(kw["tip"], cal, cal.get("poisson_ratio"))
        section = "drive"
        dr = d.get("drive", {})
        if dr.get("v_min_V", -math.inf) >= dr.get("v_max_V", math.inf):
            raise ValueError(
                f"v_min_V = {dr['v_min_V']:g} V must be < v_max_V = {dr['v_max_V']:g} V; swap them"
            )
        if dr.get("hold_max_V", 40.0) > dr.get("v_max_V", 150.0):
            raise ValueError(
                f"hold_max_V = {dr.get('hold_max_V', 40.0):g} V exceeds v_max_V = "
                f"{dr.get('v_max_V', 150.0):g} V: the driver would refuse the static hold; "
                "lower hold_max_V or raise v_max_V"
            )
        section = "sample"
        return PlantConfig(**kw)
    except ValueError as exc:
        raise RigFileError(f"rig file {src}: {section}: {exc}") from None


def _indenter(base: Indenter, sec: Mapping[str, Any], nu: float | None) -> Indenter:
    geometry = {
        "tip_radius_m": "radius_m",
        "half_angle_deg": "half_angle_deg",
        "punch_radius_m": "punch_radius_m",
    }
    kw: dict[str, Any] = {geometry[k]: v for k, v in sec.items() if k in geometry}
    if "kind" in sec:
        kw["kind"] = sec["kind"]
    if nu is not None:
        kw["poisson_ratio"] = nu
    return replace(base, **kw)


# --------------------------------------------------------------------------- overrides
_INDENTER_PARAMS = ("tip_radius_m", "half_angle_deg", "punch_radius_m")


def _overrides(d: dict) -> dict[str, dict[str, Any]]:
    """Per-node ROS parameters of the description (names as the nodes declare them)."""
    sim: dict[str, Any] = {}
    if "z_dynamics" in d:
        z = d["z_dynamics"]
        if "dc_gain_m_per_V" in z:
            sim["z_dc_gain_m_per_v"] = z["dc_gain_m_per_V"]
        if "modes" in z:
            sim["z_mode_frequency_hz"] = [m["frequency_Hz"] for m in z["modes"]]
            sim["z_mode_damping_ratio"] = [m["damping_ratio"] for m in z["modes"]]
            sim["z_mode_weight"] = [m["weight"] for m in z["modes"]]
    if "hysteresis" in d:
        sim["hysteresis_thresholds_v"] = list(d["hysteresis"]["thresholds_V"])
        sim["hysteresis_weights"] = list(d["hysteresis"]["weights"])
    if "stiffness_N_per_m" in d.get("hard_reference", {}):
        sim["hard_reference_stiffness_n_per_m"] = d["hard_reference"]["stiffness_N_per_m"]
    lever = {
        ros: d.get("cantilever", {})[key]
        for key, ros in (
            ("spring_constant_N_per_m", "spring_constant_n_per_m"),
            ("sensitivity_m_per_V", "sensitivity_m_per_v"),
        )
        if key in d.get("cantilever", {})
    }
    sim.update(lever)
    c = d.get("cantilever", {})
    for key, ros in (
        ("resonance_Hz", "cantilever_resonance_hz"),
        ("quality_factor", "cantilever_quality_factor"),
    ):
        if key in c:
            sim[ros] = c[key]
    if "temperature_K" in d.get("environment", {}):
        sim["temperature_k"] = d["environment"]["temperature_K"]
    a = d.get("approach", {})
    if "start_gap_m" in a:
        sim["surface_position_m"] = a["start_gap_m"]
    if "hamaker_constant_J" in a:
        sim["hamaker_constant_j"] = a["hamaker_constant_J"]
    if "photodiode_V_rms" in d.get("noise", {}):
        sim["noise_v_rms"] = d["noise"]["photodiode_V_rms"]
    s = d.get("sample", {})
    if "prony" in s:
        sim["prony_j0_per_pa"] = s["prony"]["J0_per_Pa"]
        sim["prony_j_per_pa"] = list(s["prony"]["J_per_Pa"])
        sim["prony_tau_s"] = list(s["prony"]["tau_s"])
    tip: dict[str, Any] = {}
    ind = d.get("indenter", {})
    if "kind" in ind:
        tip["indenter"] = ind["kind"]
    tip.update({k: ind[k] for k in _INDENTER_PARAMS if k in ind})
    if "poisson_ratio" in s:
        tip["poisson_ratio"] = s["poisson_ratio"]
    sim.update(tip)

    # What the lab believes: the truth, unless a calibration section says otherwise.
    cal = d.get("calibration", {})
    sensor = dict(lever)
    for key, ros in (
        ("spring_constant_N_per_m", "spring_constant_n_per_m"),
        ("sensitivity_m_per_V", "sensitivity_m_per_v"),
    ):
        if key in cal:
            sensor[ros] = cal[key]
    estimator = dict(tip)
    estimator.update({k: cal[k] for k in (*_INDENTER_PARAMS, "poisson_ratio") if k in cal})

    out = {"sim_plant": sim, "deflection_sensor": sensor, "compliance_estimator": estimator}
    dr = d.get("drive", {})
    driver = {
        ros: dr[key]
        for key, ros in (
            ("v_min_V", "v_min"),
            ("v_max_V", "v_max"),
            ("max_slew_V_per_s", "max_slew_v_per_s"),
        )
        if key in dr
    }
    out["z_piezo_driver"] = driver
    out["miic_learner"] = {"hold_max_v": dr["hold_max_V"]} if "hold_max_V" in dr else {}
    return {node: values for node, values in out.items() if values}
