"""Axisymmetric power-law indenters for viscoelastic (Lee-Radok) contact.

For a rigid axisymmetric indenter whose profile is a power of the radius, pressed into a
linear viscoelastic half-space under a non-decreasing contact area, Lee-Radok / Ting give

    h^m(t) = C * integral_0^t J(t - s) dP(s)                              (paper Eq. 9 form)

with the creep compliance J(t) (1/Pa, Eq. 10), the force P (N), the indentation h (m), and
the exponent m and the contact constant C of the geometry (nu: the sample's Poisson ratio):

==============  ===  ===============================  =========  ==========================
indenter        m    C                                C unit     elastic check (J = 1/E)
==============  ===  ===============================  =========  ==========================
paraboloid R    3/2  3 (1 - nu^2) / (4 sqrt(R))       m^-1/2     P = 4/3 E* sqrt(R) h^{3/2}
cone alpha      2    pi (1 - nu^2) / (2 tan(alpha))   1          P = 2/pi E* tan(alpha) h^2
flat punch a    1    (1 - nu^2) / (2 a)               m^-1       P = 2 a E* h
==============  ===  ===============================  =========  ==========================

E* = E / (1 - nu^2); alpha is the cone's half-angle (between its axis and its flank), R the
tip (sphere) radius of the paraboloid (Hertz, small-indentation limit h << R), a the radius of
the flat cylindrical punch (Sneddon).  J P is in m^2, so C is in m^(m-2).

The elastic closed forms are :func:`nbvs_ros.core.physics.contact.elastic_force_N`.  The paraboloid
is the paper's spherical tip; its constant is computed exactly as
:attr:`nbvs_ros.core.model.rig.Tip.C1_per_sqrt_m` is, so results are unchanged bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, Literal, cast

IndenterKind = Literal["paraboloid", "cone", "flat"]
#: Indenter kinds, in the order the CLI and ROS parameters list them.
INDENTERS: tuple[str, ...] = ("paraboloid", "cone", "flat")
#: Lee-Radok exponent m of each kind: h^m = C int J dP.
EXPONENTS: Mapping[str, float] = {"paraboloid": 1.5, "cone": 2.0, "flat": 1.0}
#: Unit of the contact constant C (m^(m-2)) of each kind.
CONSTANT_UNITS: Mapping[str, str] = {"paraboloid": "m^-1/2", "cone": "1", "flat": "m^-1"}
#: The geometric field each kind uses (the others are ignored and not recorded).
GEOMETRY_FIELD: Mapping[str, str] = {
    "paraboloid": "radius_m",
    "cone": "half_angle_deg",
    "flat": "punch_radius_m",
}
_LABELS = {"paraboloid": "paraboloid", "cone": "cone", "flat": "flat punch"}

#: Defaults: the paper's tip (R = 57 nm, incompressible sample); a 70 deg cone (the
#: Berkovich-equivalent half-angle of nanoindentation, 70.3 deg, rounded); a 100 nm punch.
TIP_RADIUS_M = 57e-9
HALF_ANGLE_DEG = 70.0
PUNCH_RADIUS_M = 100e-9
POISSON_RATIO = 0.5


def check_indenter_kind(kind: object) -> IndenterKind:
    """``kind`` narrowed to :data:`IndenterKind`; ValueError naming the allowed kinds."""
    if kind not in INDENTERS:
        raise ValueError(
            f"indenter kind must be one of {', '.join(INDENTERS)}, got {kind!r} (field kind)"
        )
    return cast(IndenterKind, kind)


def _number(value: object) -> float:
    """``value`` as a float, NaN if it is not a real number (so every range check fails)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        try:
            return float(value)  # type: ignore[arg-type]  # numpy scalars
        except (TypeError, ValueError):
            return math.nan
    return float(value)


def _positive(value: object) -> bool:
    v = _number(value)
    return math.isfinite(v) and v > 0


@dataclass(frozen=True, eq=False)
class Indenter:
    """A rigid power-law indenter and the sample's Poisson ratio (SI; angles in degrees).

    kind: 'paraboloid' (spherical tip, Hertz), 'cone' (Sneddon) or 'flat' (cylindrical punch).
    radius_m: paraboloid tip radius R (m), used by the paraboloid only (paper: 57 nm).
    half_angle_deg: cone half-angle alpha (deg, in (0, 90)), used by the cone only.
    punch_radius_m: flat-punch radius a (m), used by the flat punch only.
    poisson_ratio: the sample's nu in (-1, 0.5] (paper: 0.5, incompressible).

    Only the field of the chosen kind is validated and recorded (:meth:`to_dict`); the others
    keep whatever value they were given and have no effect, so equality (and the hash)
    compares the contact law: the kind, its own parameter and the Poisson ratio.
    """

    kind: str = "paraboloid"
    radius_m: float = TIP_RADIUS_M
    half_angle_deg: float = HALF_ANGLE_DEG
    punch_radius_m: float = PUNCH_RADIUS_M
    poisson_ratio: float = POISSON_RATIO

    def __post_init__(self) -> None:
        kind = check_indenter_kind(self.kind)
        nu = self.poisson_ratio
        if not -1.0 < _number(nu) <= 0.5:
            raise ValueError(f"Poisson ratio must be in (-1, 0.5], got {nu} (field poisson_ratio)")
        if kind == "paraboloid" and not _positive(self.radius_m):
            raise ValueError(
                f"tip radius must be > 0 m, got {self.radius_m} "
                "(field radius_m of the paraboloid; allowed (0, inf) m)"
            )
        if kind == "cone" and not 0.0 < _number(self.half_angle_deg) < 90.0:
            raise ValueError(
                f"cone half-angle must be in (0, 90) deg, got {self.half_angle_deg} "
                "(field half_angle_deg, the angle between the axis and the flank)"
            )
        if kind == "flat" and not _positive(self.punch_radius_m):
            raise ValueError(
                f"punch radius must be > 0 m, got {self.punch_radius_m} "
                "(field punch_radius_m of the flat punch; allowed (0, inf) m)"
            )

    def _law(self) -> tuple[str, float, float]:
        return (self.kind, getattr(self, GEOMETRY_FIELD[self.kind]), self.poisson_ratio)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Indenter):
            return NotImplemented
        return self._law() == other._law()

    def __hash__(self) -> int:
        return hash(self._law())

    # -- constructors -------------------------------------------------------------------
    @classmethod
    def paraboloid(
        cls, radius_m: float = TIP_RADIUS_M, poisson_ratio: float = POISSON_RATIO
    ) -> Indenter:
        """Spherical (paraboloidal) tip of radius R (m): Hertz, m = 3/2."""
        return cls("paraboloid", radius_m=radius_m, poisson_ratio=poisson_ratio)

    @classmethod
    def cone(
        cls, half_angle_deg: float = HALF_ANGLE_DEG, poisson_ratio: float = POISSON_RATIO
    ) -> Indenter:
        """Cone of half-angle alpha (deg): Sneddon, m = 2."""
        return cls("cone", half_angle_deg=half_angle_deg, poisson_ratio=poisson_ratio)

    @classmethod
    def flat(
        cls, punch_radius_m: float = PUNCH_RADIUS_M, poisson_ratio: float = POISSON_RATIO
    ) -> Indenter:
        """Flat cylindrical punch of radius a (m): m = 1."""
        return cls("flat", punch_radius_m=punch_radius_m, poisson_ratio=poisson_ratio)

    @classmethod
    def from_args(
        cls,
        kind: str | None = None,
        *,
        radius_m: float | None = None,
        half_angle_deg: float | None = None,
        punch_radius_m: float | None = None,
        poisson_ratio: float | None = None,
        base: Indenter | None = None,
        names: Mapping[str, str] | None = None,
    ) -> Indenter:
        """The indenter of CLI-like options: ``None`` keeps the value of ``base``.

        ``base`` (default ``Indenter()``, the paper's tip) supplies the kind and every value
        not given, e.g. the indenter recorded in a bag.  A geometric value given for another
        kind than the resulting one (a half-angle for a flat punch) is refused rather than
        ignored.  ``names`` maps field names to how the caller spells them in messages
        (``{"radius_m": "--tip-radius"}``).  Raises ValueError with one line.
        """
        base = base if base is not None else cls()
        label = {
            "kind": "kind",
            "radius_m": "radius_m",
            "half_angle_deg": "half_angle_deg",
            "punch_radius_m": "punch_radius_m",
            **(names or {}),
        }
        new_kind = check_indenter_kind(base.kind if kind is None else kind)
        given = {
            k: float(v)
            for k, v in (
                ("radius_m", radius_m),
                ("half_angle_deg", half_angle_deg),
                ("punch_radius_m", punch_radius_m),
            )
            if v is not None
        }
        for name in given:
            if name != GEOMETRY_FIELD[new_kind]:
                owner = next(k for k, f in GEOMETRY_FIELD.items() if f == name)
                raise ValueError(
                    f"{label[name]} applies to the {_LABELS[owner]} only, not to the "
                    f"{_LABELS[new_kind]}: drop it or choose {label['kind']} {owner}"
                )
        if poisson_ratio is not None:
            given["poisson_ratio"] = float(poisson_ratio)
        return replace(base, kind=new_kind, **given)

    # -- the contact law ------------------------------------------------------------------
    @property
    def exponent(self) -> float:
        """Lee-Radok exponent m (1.5 paraboloid, 2 cone, 1 flat punch): h^m = C int J dP."""
        return EXPONENTS[self.kind]

    @property
    def constant(self) -> float:
        """Contact constant C of h^m = C int J dP, in m^(m-2) (:data:`CONSTANT_UNITS`)."""
        nu2 = self.poisson_ratio**2
        if self.kind == "paraboloid":
            # the very expression of Tip.C1_per_sqrt_m (bit-identical results)
            return 3.0 * (1.0 - nu2) / (4.0 * self.radius_m**0.5)
        if self.kind == "cone":
            return math.pi * (1.0 - nu2) / (2.0 * math.tan(math.radians(self.half_angle_deg)))
        return (1.0 - nu2) / (2.0 * self.punch_radius_m)

    @property
    def constant_unit(self) -> str:
        """Unit of :attr:`constant`: 'm^-1/2', '1' or 'm^-1'."""
        return CONSTANT_UNITS[self.kind]

    @property
    def C1_per_sqrt_m(self) -> float:
        """The paraboloid's constant C1 = 3 (1 - nu^2) / (4 sqrt(R)) (m^-1/2, Eq. 9).

        Raises ValueError for another kind (use :attr:`constant`).
        """
        if self.kind != "paraboloid":
            raise ValueError(
                f"C1_per_sqrt_m is the paraboloid's constant; a {_LABELS[self.kind]} has "
                f"C = {self.constant:.6g} {self.constant_unit} (use Indenter.constant)"
            )
        return self.constant

    # -- description ----------------------------------------------------------------------
    @property
    def label(self) -> str:
        """'paraboloid', 'cone' or 'flat punch'."""
        return _LABELS[self.kind]

    @property
    def parameters(self) -> dict[str, float]:
        """The fields this kind uses: its geometric parameter and the Poisson ratio."""
        g = GEOMETRY_FIELD[self.kind]
        return {g: float(getattr(self, g)), "poisson_ratio": float(self.poisson_ratio)}

    def to_dict(self) -> dict[str, Any]:
        """JSON record: kind, parameters, exponent m, constant C and its unit."""
        return {
            "kind": self.kind,
            **self.parameters,
            "exponent": self.exponent,
            "constant": self.constant,
            "constant_unit": self.constant_unit,
        }

    def describe(self) -> str:
        """One line, e.g. 'cone, half-angle 70 deg, nu 0.5: h^2 = C int J dP, C = 0.4288'."""
        geometry = {
            "paraboloid": f"tip radius {self.radius_m:.4g} m",
            "cone": f"half-angle {self.half_angle_deg:.4g} deg",
            "flat": f"punch radius {self.punch_radius_m:.4g} m",
        }[self.kind]
        m = {1.5: "^3/2", 2.0: "^2", 1.0: ""}[self.exponent]
        unit = " (dimensionless)" if self.constant_unit == "1" else f" {self.constant_unit}"
        return (
            f"{self.label}, {geometry}, nu {self.poisson_ratio:g}: h{m} = C int J dP, "
            f"C = {self.constant:.4g}{unit}"
        )
