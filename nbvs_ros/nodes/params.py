"""Declarative node parameters: descriptors with units and ranges, validated on every change.

Each node lists its parameters as :class:`Param` rows (defaults taken from the core
dataclasses, i.e. the paper's rig) and calls :func:`declare`.  A value outside its range, of
the wrong type or not among the allowed choices is refused with one message naming the node,
the parameter, the value and what is allowed - at start-up (from ``--params-file``) and at
run time (``ros2 param set``).
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

import yaml
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

from ..core.model.indenter import INDENTERS, Indenter
from ..core.model.rig import Calibration
from ..errors import NbvsError
from ..graph import ros_name
from .defaults import CalibrationStderrDefaults

BIG = 1.0e300  # "unbounded" side of a FloatingPointRange (inf is not portable over DDS)


class ParameterError(NbvsError, ValueError):
    """An invalid parameter value; the message names node, parameter, value and range."""


@dataclass(frozen=True)
class Param:
    """One parameter: name, default (its type is the parameter's type), unit, range."""

    name: str
    default: Any
    description: str
    unit: str = ""
    min: float | None = None
    max: float | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = False
    #: The core dataclass field this parameter sets (``sample_rate_Hz`` for ``sample_rate_hz``).
    field: str = ""

    def allowed(self) -> str:
        if isinstance(self.default, bool):
            return "true or false"
        if isinstance(self.default, list):
            if self.min is not None or self.max is not None:
                lo = "-inf" if self.min is None else f"{self.min:g}"
                hi = "inf" if self.max is None else f"{self.max:g}"
                return f"a list of values in [{lo}, {hi}]" + (f" {self.unit}" if self.unit else "")
            return "a list" + (f" in {self.unit}" if self.unit else "")
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if isinstance(self.default, str):
            return "a string"
        lo = "-inf" if self.min is None else f"{self.min:g}"
        hi = "inf" if self.max is None else f"{self.max:g}"
        return f"[{lo}, {hi}]" + (f" {self.unit}" if self.unit else "")

    def check(self, value: Any) -> str | None:
        """None if ``value`` is allowed, else the reason."""
        if self.choices is not None and value not in self.choices:
            return f"not {self.allowed()}"
        if isinstance(value, list | tuple) and (self.min is not None or self.max is not None):
            for i, v in enumerate(value):
                reason = replace(self, default=0.0).check(v)
                if reason:
                    return f"element {i} = {v!r} is {reason}"
            return None
        if isinstance(value, int | float) and not isinstance(value, bool):
            if isinstance(value, float) and not math.isfinite(value):
                return "not finite"
            if (self.min is not None and value < self.min) or (
                self.max is not None and value > self.max
            ):
                return f"outside {self.allowed()}"
        return None

    def descriptor(self) -> ParameterDescriptor:
        unit = f" [{self.unit}]" if self.unit else ""
        extra = f" ({self.allowed()})" if self.choices else ""
        frozen = " (read-only while running: set it in the params file, restart the node)"
        d = ParameterDescriptor(
            name=self.name,
            description=f"{self.description}{unit}{extra}{frozen if self.read_only else ''}",
            read_only=self.read_only,
        )
        if isinstance(self.default, bool) or self.choices is not None:
            return d
        if isinstance(self.default, int) and (self.min is not None or self.max is not None):
            d.integer_range = [
                IntegerRange(
                    from_value=int(self.min if self.min is not None else -(2**62)),
                    to_value=int(self.max if self.max is not None else 2**62),
                    step=1,
                )
            ]
        elif isinstance(self.default, float) and (self.min is not None or self.max is not None):
            d.floating_point_range = [
                FloatingPointRange(
                    from_value=float(self.min if self.min is not None else -BIG),
                    to_value=float(self.max if self.max is not None else BIG),
                    step=0.0,
                )
            ]
        return d


def field_param(
    owner: Any,
    field: str,
    description: str,
    unit: str = "",
    min: float | None = None,
    max: float | None = None,
    *,
    prefix: str = "",
    **kw: Any,
) -> Param:
    """The parameter of core dataclass field ``owner.field``: its ROS name (``prefix`` +
    :func:`~nbvs_ros.graph.ros_name`), its default (the field's value: the rig's default)."""
    return Param(
        prefix + ros_name(field),
        getattr(owner, field),
        description,
        unit,
        min,
        max,
        field=field,
        **kw,
    )


def calibration_params(purpose: str = "") -> tuple[Param, ...]:
    """K_t, C_t and their standard errors (0 = unknown) as parameters: the deflection
    sensor's calibration, and the same four on the compliance estimator for the uncertainty
    budget (``purpose`` is appended to the K_t / C_t descriptions there)."""
    c = Calibration()
    stderr = CalibrationStderrDefaults()
    tail = f" {purpose}" if purpose else ""
    return (
        field_param(
            c,
            "spring_constant_N_per_m",
            f"cantilever stiffness K_t (thermal-noise calibration){tail}",
            "N/m",
            1e-4,
            1e3,
        ),
        field_param(
            c,
            "sensitivity_m_per_V",
            f"deflection sensitivity C_t (from a force curve on the hard reference){tail}",
            "m/V",
            1e-12,
            1e-3,
        ),
        Param(
            "spring_constant_stderr_n_per_m",
            stderr.spring_constant_stderr_n_per_m,
            "standard error of K_t for the uncertainty budget (0 = unknown)",
            "N/m",
            0.0,
            1e3,
        ),
        Param(
            "sensitivity_stderr_m_per_v",
            stderr.sensitivity_stderr_m_per_v,
            "standard error of C_t for the uncertainty budget (0 = unknown)",
            "m/V",
            0.0,
            1e-3,
        ),
    )


def indenter_params(default: Indenter, *, read_only: bool = False) -> tuple[Param, ...]:
    """The parameters of :class:`~nbvs_ros.core.model.indenter.Indenter` ``default`` (its fields).

    ``indenter`` (kind: paraboloid, cone, flat), ``tip_radius_m`` (paraboloid R),
    ``half_angle_deg`` (cone), ``punch_radius_m`` (flat punch) and ``poisson_ratio``; each
    geometric value is used only by its kind.  ROS ranges are closed, so the cone's open
    (0, 90) deg is [0.1, 89.9] deg here.
    """
    kw: dict[str, Any] = {"read_only": read_only}
    return (
        Param(
            "indenter",
            default.kind,
            "contact geometry: paraboloid (spherical tip, h^3/2), cone (h^2), flat punch (h)",
            choices=INDENTERS,
            field="kind",
            **kw,
        ),
        field_param(
            default,
            "radius_m",
            "paraboloid tip radius R (Eq. 9)",
            "m",
            1e-10,
            1e-3,
            prefix="tip_",
            **kw,
        ),
        field_param(
            default,
            "half_angle_deg",
            "cone half-angle (axis to flank), indenter cone",
            "deg",
            0.1,
            89.9,
            **kw,
        ),
        field_param(
            default,
            "punch_radius_m",
            "flat punch radius a, indenter flat",
            "m",
            1e-10,
            1e-3,
            **kw,
        ),
        field_param(
            default, "poisson_ratio", "sample Poisson ratio nu (Eq. 9)", "", -0.99, 0.5, **kw
        ),
    )


def core_kwargs(cls: type, params: Sequence[Param], values: Mapping[str, Any]) -> dict[str, Any]:
    """Constructor keywords of core dataclass ``cls`` from parameter ``values``: the one place
    where ROS parameter names become core field names."""
    names = {f.name for f in fields(cls)}
    return {p.field: values[p.name] for p in params if p.field in names}


#: Overrides rclpy itself consumes (besides the parameters it has declared by the time
#: :func:`declare` runs, such as ``use_sim_time`` and ``start_type_description_service``).
ROS_INTERNAL_PREFIXES = ("qos_overrides.",)


def declare(node, params: Sequence[Param]) -> dict[str, Any]:
    """Declare ``params`` on ``node`` and return their values; raise ParameterError if bad.

    A parameter given to the node (params file, ``-p``) that is not among ``params`` - a
    misspelt ``vmax`` for ``v_max`` - is refused too: silently ignored, the node would run on
    the default.  Also installs a set-parameters callback that refuses invalid changes with
    the same message, so a running node never holds an invalid value, and keeps the returned
    dict up to date after every accepted change: a node reads ``values[name]`` when it uses
    the value, so a change applies from then on.  A parameter consumed once (at start-up or
    configure) must be declared ``read_only``: ROS then refuses to change it.
    """
    table = {p.name: p for p in params}
    values: dict[str, Any] = {}
    _refuse_unknown(node, table)
    for p in params:
        override = getattr(node, "_parameter_overrides", {}).get(p.name)
        given = override.value if override is not None else p.default
        try:
            values[p.name] = node.declare_parameter(p.name, p.default, p.descriptor()).value
        except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
            kind = type(p.default).__name__
            reason = (
                f"expected a {kind}"
                if isinstance(exc, InvalidParameterTypeException)
                else f"outside {p.allowed()}"
            )
            raise ParameterError(_message(node, p, given, reason)) from None
        problem = p.check(values[p.name])
        if problem:
            raise ParameterError(_message(node, p, values[p.name], problem))

    def on_set(changes) -> SetParametersResult:
        for change in changes:
            p = table.get(change.name)
            if p is None:
                continue
            reason = p.check(change.value)
            if reason:
                return SetParametersResult(
                    successful=False, reason=_message(node, p, change.value, reason)
                )
        return SetParametersResult(successful=True)

    def after_set(changes) -> None:
        # The returned dict stays live: nodes read ``self.p[...]`` when they use a value,
        # so every accepted change applies (values used once at start-up are read_only).
        for change in changes:
            if change.name in table:
                values[change.name] = change.value

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(after_set)
    return values


def _refuse_unknown(node, table: Mapping[str, Param]) -> None:
    """ParameterError naming the node, the unknown keys, their file and the allowed names."""
    given = getattr(node, "_parameter_overrides", {})
    unknown = [
        name
        for name in given
        if name not in table
        and not node.has_parameter(name)  # declared by rclpy itself (use_sim_time, ...)
        and not name.startswith(ROS_INTERNAL_PREFIXES)
    ]
    if not unknown:
        return
    keys = []
    for name in unknown:
        where = _given_where(node.get_name(), name)
        keys.append(f"{name} ({where})" if where else name)
    raise ParameterError(
        f"{node.get_name()} has no parameter{'s' if len(unknown) > 1 else ''} "
        f"{', '.join(keys)}; allowed: {', '.join(table)}. Fix the name or remove it"
    )


def _given_where(node_name: str, key: str, argv: Sequence[str] | None = None) -> str:
    """Where ``key`` was given to the node: 'in <params file>', 'on the command line' or ''."""
    args = list(sys.argv if argv is None else argv)
    files = [args[i + 1] for i, a in enumerate(args[:-1]) if a == "--params-file"]
    for path in files:
        try:
            with open(path, encoding="utf-8") as f:
                doc = yaml.safe_load(f)
        except (OSError, yaml.YAMLError):
            continue
        for section in (doc or {}).values() if isinstance(doc, dict) else ():
            ros = section.get("ros__parameters") if isinstance(section, dict) else None
            if isinstance(ros, dict) and key in _flatten(ros):
                return f"in {path}"
    if any(a.startswith(f"{key}:=") or a.startswith(f"{node_name}:{key}:=") for a in args):
        return "on the command line"
    return ""


def _flatten(tree: Mapping[str, Any], prefix: str = "") -> set[str]:
    """Dotted names of a nested ``ros__parameters`` mapping (as rclpy names them)."""
    names: set[str] = set()
    for k, v in tree.items():
        if isinstance(v, dict):
            names |= _flatten(v, f"{prefix}{k}.")
        else:
            names.add(f"{prefix}{k}")
    return names


def _message(node, p: Param, value: Any, reason: str) -> str:
    return (
        f"parameter {node.get_name()}.{p.name} = {value!r} is invalid ({reason}); allowed: "
        f"{p.allowed()}. Fix it in the node's params file (config/{node.get_name()}.yaml) "
        "or on the command line"
    )


def params_yaml(node_name: str, params: Sequence[Param]) -> str:
    """The ``config/<node>.yaml`` text for ``params`` (defaults, with units and ranges)."""
    lines = [
        f"# {node_name} parameters, SI units; defaults are the paper's rig.",
        f"{node_name}:",
        "  ros__parameters:",
    ]
    for p in params:
        value = (
            "true"
            if p.default is True
            else "false"
            if p.default is False
            else (_yaml_str(p.default) if isinstance(p.default, str) else json.dumps(p.default))
        )
        lines.append(f"    {p.name}: {value}  # {p.description}; {p.allowed()}")
    return "\n".join(lines) + "\n"


def _yaml_str(text: str) -> str:
    """``text`` as a YAML scalar that reads back as this string (quoted when needed: an
    empty string would otherwise read as null)."""
    return text if text and yaml.safe_load(text) == text else json.dumps(text)
