"""Power-law indenters: constants against the textbook elastic closed forms, validation, factory.

Truths: Hertz (paraboloid) P = 4/3 E* sqrt(R) h^{3/2}, Sneddon (cone)
P = 2/pi E* tan(alpha) h^2, flat punch P = 2 a E* h, E* = E / (1 - nu^2).  With an elastic
sample (J = 1/E) the Lee-Radok form h^m = C J P must give the same force.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from nbvs_ros.core.model.indenter import INDENTERS, Indenter
from nbvs_ros.core.model.rig import Tip, as_indenter
from nbvs_ros.core.physics.contact import elastic_force_N, hertz_force_N

E = 1.5e6  # Pa
NU = 0.3
H = np.geomspace(1e-10, 3e-7, 25)  # m


def textbook_force_N(ind: Indenter, h: np.ndarray) -> np.ndarray:
    """Closed-form elastic force (N), written out independently of the package."""
    e_star = E / (1 - ind.poisson_ratio**2)
    if ind.kind == "paraboloid":
        return 4 / 3 * e_star * math.sqrt(ind.radius_m) * h**1.5
    if ind.kind == "cone":
        return 2 / math.pi * e_star * math.tan(math.radians(ind.half_angle_deg)) * h**2
    return 2 * ind.punch_radius_m * e_star * h


CASES = [
    (Indenter.paraboloid(200e-9, NU), 1.5, "m^-1/2"),
    (Indenter.cone(70.0, NU), 2.0, "1"),
    (Indenter.cone(20.0, 0.5), 2.0, "1"),
    (Indenter.flat(150e-9, NU), 1.0, "m^-1"),
]


@pytest.mark.parametrize(("ind", "m", "unit"), CASES, ids=lambda x: getattr(x, "kind", x))
def test_lee_radok_constant_agrees_with_the_elastic_closed_form(ind, m, unit) -> None:
    assert ind.exponent == m and ind.constant_unit == unit
    # h^m = C J P with J = 1/E  <=>  P = E h^m / C
    np.testing.assert_allclose(E * H**m / ind.constant, textbook_force_N(ind, H), rtol=1e-13)
    np.testing.assert_allclose(elastic_force_N(H, E, ind), textbook_force_N(ind, H), rtol=1e-13)
    assert elastic_force_N(-1e-9, E, ind) == 0.0


def test_constants_in_si_units_scale_with_the_geometry() -> None:
    # C in m^(m-2): R^-1/2 for the sphere, dimensionless for the cone, 1/a for the punch
    assert Indenter.paraboloid(4e-6).constant == pytest.approx(
        Indenter.paraboloid(1e-6).constant / 2
    )
    assert Indenter.flat(2e-6).constant == pytest.approx(Indenter.flat(1e-6).constant / 2)
    assert Indenter.cone(45.0, 0.5).constant == pytest.approx(math.pi * 0.75 / 2, rel=1e-15)


def test_paraboloid_is_todays_tip_bit_for_bit() -> None:
    for R, nu in ((57e-9, 0.5), (123e-9, 0.31), (2e-6, -0.2)):
        tip = Tip(R, nu)
        ind = tip.indenter
        assert ind == Indenter("paraboloid", radius_m=R, poisson_ratio=nu)
        assert ind.constant == tip.C1_per_sqrt_m  # exact, not approximate
        assert ind.C1_per_sqrt_m == tip.C1_per_sqrt_m
        np.testing.assert_array_equal(elastic_force_N(H, E, ind), hertz_force_N(H, E, tip))
    assert Indenter() == Tip().indenter == as_indenter(None) == as_indenter(Tip())
    assert Indenter().constant == 3 * (1 - 0.25) / (4 * math.sqrt(57e-9))


def test_c1_of_another_kind_is_refused() -> None:
    with pytest.raises(ValueError, match="paraboloid's constant.*cone"):
        _ = Indenter.cone().C1_per_sqrt_m


def test_to_dict_records_kind_parameters_exponent_and_constant() -> None:
    d = Indenter.cone(65.0, 0.4).to_dict()
    assert d == {
        "kind": "cone",
        "half_angle_deg": 65.0,
        "poisson_ratio": 0.4,
        "exponent": 2.0,
        "constant": math.pi * (1 - 0.16) / (2 * math.tan(math.radians(65.0))),
        "constant_unit": "1",
    }
    assert set(Indenter.flat(1e-7).to_dict()) >= {"punch_radius_m", "exponent", "constant"}
    assert "radius_m" in Indenter().to_dict() and "half_angle_deg" not in Indenter().to_dict()


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        (dict(kind="pyramid"), r"one of paraboloid, cone, flat.*'pyramid'.*kind"),
        (dict(kind="paraboloid", radius_m=-1.0), r"tip radius must be > 0 m.*radius_m.*\(0, inf\)"),
        (dict(kind="paraboloid", radius_m=float("nan")), r"radius_m"),
        (dict(kind="cone", half_angle_deg=90.0), r"\(0, 90\) deg.*half_angle_deg"),
        (dict(kind="cone", half_angle_deg=0.0), r"\(0, 90\) deg.*half_angle_deg"),
        (dict(kind="cone", half_angle_deg="steep"), r"half_angle_deg"),
        (dict(kind="flat", punch_radius_m=0.0), r"punch radius must be > 0 m.*punch_radius_m"),
        (dict(poisson_ratio=0.6), r"Poisson ratio must be in \(-1, 0.5\].*poisson_ratio"),
        (dict(poisson_ratio=-1.0), r"poisson_ratio"),
    ],
)
def test_bad_values_give_one_line_naming_field_and_range(kwargs, pattern) -> None:
    with pytest.raises(ValueError, match=pattern) as err:
        Indenter(**kwargs)
    assert "\n" not in str(err.value)


def test_only_the_kinds_own_parameter_is_validated_and_compared() -> None:
    # a cone does not care about a radius (a recorded bag of a cone session may carry R = 0)
    assert Indenter("cone", radius_m=0.0).constant == Indenter.cone().constant
    assert Indenter("cone", radius_m=0.0) == Indenter.cone()
    assert Indenter("flat", half_angle_deg=-5.0).exponent == 1.0
    assert len({Indenter("flat", half_angle_deg=-5.0), Indenter.flat()}) == 1
    assert Indenter.cone(70.0) != Indenter.cone(71.0) != Indenter.cone(71.0, 0.4)
    assert Indenter.paraboloid() != Indenter.flat() and Indenter() != Tip()


def test_factory_from_cli_like_arguments() -> None:
    assert Indenter.from_args() == Indenter()
    assert Indenter.from_args("cone", half_angle_deg=60) == Indenter.cone(60.0)
    assert Indenter.from_args("flat", punch_radius_m=2e-7, poisson_ratio=0.4) == Indenter.flat(
        2e-7, 0.4
    )
    base = Indenter.cone(35.0, 0.45)  # e.g. recorded in a bag
    assert Indenter.from_args(base=base) == base
    assert Indenter.from_args(half_angle_deg=40, base=base) == Indenter.cone(40.0, 0.45)
    assert Indenter.from_args("paraboloid", base=base).kind == "paraboloid"
    names = {"half_angle_deg": "--half-angle-deg", "kind": "--indenter"}
    with pytest.raises(
        ValueError, match="--half-angle-deg applies to the cone only.*--indenter cone"
    ):
        Indenter.from_args(half_angle_deg=70, names=names)
    with pytest.raises(
        ValueError, match="radius_m applies to the paraboloid only, not to the cone"
    ):
        Indenter.from_args(radius_m=1e-7, base=base)
    with pytest.raises(ValueError, match=r"\(0, 90\) deg"):
        Indenter.from_args("cone", half_angle_deg=120)


def test_kinds_and_describe() -> None:
    assert INDENTERS == ("paraboloid", "cone", "flat")
    assert Indenter.cone(70.0).describe().startswith("cone, half-angle 70 deg, nu 0.5: h^2")
    assert "h = C int J dP" in Indenter.flat().describe()
    assert "h^3/2" in Indenter().describe()
    with pytest.raises(ValueError, match="Indenter or a Tip"):
        as_indenter("sphere")  # type: ignore[arg-type]
