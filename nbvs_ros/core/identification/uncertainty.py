"""Calibration error sources (K_t, C_t, indenter size, nu) and how they move every Prony parameter.

The fit's standard errors (``prony_fit``, Jacobian covariance) are *statistical*: they say how
well the record determines J(t) for a given calibration.  The calibration constants carry their
own errors, which this module propagates analytically.

Derivation (absolute indentation)
---------------------------------
With Eq. 6-7 the records are P = K_t C_t d_S and h = C_t (d_H - d_S).  For a power-law
indenter the Lee-Radok law reads h^m(t) = C * integral J(t - s) dP(s), so the estimated

    jw J(jw) = F[h^m] / (C F[P])          (Eq. 8 x jw for m = 3/2, C = C1 of Eq. 9)

scales, for fixed photodiode records, as C_t^m / (C K_t C_t) = C_t^(m - 1) / (C K_t).  Call
that factor s.  Every J (J0 and each J_i) is multiplied by the same s and the retardation
times tau_i do not move: the model jw J(jw) = J0 + sum J_i jw tau_i / (1 + jw tau_i) is linear
in the amplitudes, and the fit (weights, spike flags, model-error floor, tau bounds) is
invariant under a common scale of the data.  Hence, to first order,

    d ln J0 = d ln J_i = d ln s = (m - 1) d ln C_t - d ln K_t - sum_p (d ln C / d p) dp
    d tau_i = 0,   d ln E(0) = d ln E(inf) = -d ln s

and var(ln s) = sum over sources of (d ln s / d p)^2 sigma_p^2 (independent sources).  The
calibration covariance of (J0, J_1..J_n, tau_1..tau_n) is var(ln s) g g^T with
g = (J0, J_1..J_n, 0..0); the total covariance is the statistical one plus this.  Each source
also gets its exact +1 sigma effect, ln s(p + sigma) - ln s(p), from the closed form of C: a
10 % larger paraboloid radius moves both moduli by 1 - 1/sqrt(1.1) = 4.65 % (first order 5 %).

Indenters (Lee-Radok constants C and exponents m of the power-law indenters):

* paraboloid of radius R: m = 3/2, C = 3 (1 - nu^2) / (4 sqrt R): d ln C/dR = -1/(2R);
* cone of half-angle alpha: m = 2, C = pi (1 - nu^2) / (2 tan alpha):
  d ln C/d alpha = -1/(sin alpha cos alpha);
* flat punch of radius a: m = 1, C = (1 - nu^2) / (2 a): d ln C/da = -1/a (C_t drops out);
* for all: d ln C/d nu = -2 nu / (1 - nu^2).

:func:`indenter_sources` takes m and the (d ln C/dp, exact ratio) of each size parameter, so
any geometry plugs in; :func:`paraboloid_sources`, :func:`cone_sources` and
:func:`flat_punch_sources` are the convenience forms.

Where the scaling argument needs care
-------------------------------------
* Self-consistent static indentation (``StaticOptions(mode='self_consistent')``): the offset h0 is
  solved from the DC identity mean((h_dyn + h0)^m) = C J0 mean(P) with the fitted J0.  The fixed
  point is equivariant too (h0 scales with C_t; K_t and C leave it unchanged), so the same s holds
  *at a converged fixed point* (checked numerically by rerunning the analysis with perturbed K_t,
  C_t, R in ``tests/core/test_uncertainty.py``).  When the iteration did not converge the answer
  depends on where it stopped and the scaling fails (seen: 0.75 % off for a 10 % K_t change), so
  the budget warns and its calibration part is not trustworthy.
* Records given as force (N) and indentation (m): K_t and C_t errors can only be propagated
  when their nominal values are known (pass the calibration); otherwise they are listed as
  unknown.
* A source whose standard error is unknown (None; 0 in the ROS parameters) is left out and
  named in ``UncertaintyBudget.unknown``: the calibration error is then a lower bound.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from ..model.rig import Calibration, Tip

#: Source names, in the order they are reported.
SOURCE_NAMES = ("spring_constant", "sensitivity", "size", "poisson_ratio")


def _check_stderr(name: str, value: float | None) -> float | None:
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0:
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}: pass a standard error")
    return v


@dataclass(frozen=True)
class CalibrationUncertainty:
    """Standard errors of the calibration constants; None = unknown (left out, named).

    Attributes
    ----------
    spring_constant_stderr_N_per_m : float or None
        sigma of K_t (N/m).
    sensitivity_stderr_m_per_V : float or None
        sigma of C_t (m/V).
    size_stderr : float or None
        sigma of the indenter's size parameter: tip radius R (m) for the paraboloid, half-angle
        alpha (rad) for a cone, punch radius a (m).
    poisson_ratio_stderr : float or None
        sigma of nu (dimensionless).
    """

    spring_constant_stderr_N_per_m: float | None = None
    sensitivity_stderr_m_per_V: float | None = None
    size_stderr: float | None = None
    poisson_ratio_stderr: float | None = None

    def __post_init__(self) -> None:
        for f in (
            "spring_constant_stderr_N_per_m",
            "sensitivity_stderr_m_per_V",
            "size_stderr",
            "poisson_ratio_stderr",
        ):
            object.__setattr__(self, f, _check_stderr(f, getattr(self, f)))

    @classmethod
    def from_recorded(cls, values: Mapping[str, float | None]) -> CalibrationUncertainty:
        """From recorded values where 0 (the ROS parameters' default) means unknown."""

        def known(key: str) -> float | None:
            v = values.get(key)
            return None if v is None or float(v) == 0.0 else float(v)

        return cls(
            known("spring_constant_stderr_N_per_m"),
            known("sensitivity_stderr_m_per_V"),
            known("size_stderr"),
            known("poisson_ratio_stderr"),
        )

    @property
    def any_known(self) -> bool:
        return any(
            v is not None
            for v in (
                self.spring_constant_stderr_N_per_m,
                self.sensitivity_stderr_m_per_V,
                self.size_stderr,
                self.poisson_ratio_stderr,
            )
        )


@dataclass(frozen=True)
class Source:
    """One calibration input and its effect on the common compliance scale s.

    ``dlns_dp``: d ln s / dp (1/unit of p); ``lns_plus``: exact ln s(p + sigma) - ln s(p)
    (None when sigma is unknown or there is no closed form); ``stderr`` None = unknown.
    """

    name: str
    label: str
    value: float | None
    stderr: float | None
    unit: str
    dlns_dp: float
    lns_plus: float | None

    @property
    def known(self) -> bool:
        return self.stderr is not None and self.value is not None

    @property
    def rel_stderr(self) -> float:
        """|d ln s/dp| sigma_p: this source's relative stderr of every J and both moduli."""
        return abs(self.dlns_dp) * self.stderr if self.known else 0.0  # type: ignore[operator]

    @property
    def modulus_shift_plus(self) -> float | None:
        """Exact relative change of both moduli for p -> p + sigma: 1/s ratio - 1."""
        return None if self.lns_plus is None else math.expm1(-self.lns_plus)

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "label": self.label,
            "value": self.value,
            "stderr": self.stderr,
            "unit": self.unit,
            "dlnJ_dp": self.dlns_dp,
            "relative_stderr": self.rel_stderr if self.known else None,
            "modulus_shift_plus_one_sigma": self.modulus_shift_plus,
        }


def _ratio_source(
    name: str,
    label: str,
    unit: str,
    value: float | None,
    stderr: float | None,
    dlns_dp: float,
    lns_of: Callable[[float], float] | None,
) -> Source:
    plus = None
    if value is not None and stderr is not None and lns_of is not None:
        try:
            plus = float(lns_of(value + stderr) - lns_of(value))
        except (ValueError, ZeroDivisionError):
            plus = None
        if plus is not None and not math.isfinite(plus):
            plus = None
    return Source(name, label, value, stderr if value is not None else None, unit, dlns_dp, plus)


#: One size parameter of C: (d ln C/dp at the nominal value, exact ln C as a function of p).
SizeTerm = tuple[float, Callable[[float], float] | None]


def indenter_sources(
    *,
    m: float,
    size_name: str,
    size_label: str,
    size_unit: str,
    size_value: float,
    size_term: SizeTerm,
    poisson_ratio: float,
    uncertainty: CalibrationUncertainty,
    calibration: Calibration | None = None,
) -> tuple[Source, ...]:
    """Sources for a power-law indenter h^m = C J * P with C = c(size) (1 - nu^2).

    Parameters
    ----------
    m : float
        Indentation exponent (3/2 paraboloid, 2 cone, 1 flat punch).
    size_name, size_label, size_unit : str
        Name, text label and unit of the size parameter (``'tip_radius'``, ``'R'``, ``'m'``).
    size_value : float
        Its nominal value.
    size_term : (float, callable or None)
        d ln C / d size at ``size_value`` and ln C as a function of size (up to a constant)
        for the exact +1 sigma shift.
    poisson_ratio : float
        Nominal nu; C is proportional to (1 - nu^2) for every indenter here.
    uncertainty : CalibrationUncertainty
        The standard errors.
    calibration : Calibration or None
        Nominal K_t (N/m), C_t (m/V); without it those sources are unknown.

    Returns
    -------
    tuple of Source
        K_t, C_t, size, nu, each with d ln s/dp where s = C_t^(m-1) / (C K_t).
    """
    u = uncertainty
    K = calibration.spring_constant_N_per_m if calibration is not None else None
    Ct = calibration.sensitivity_m_per_V if calibration is not None else None
    nu = float(poisson_ratio)
    dlnC_dsize, lnC_size = size_term
    return (
        _ratio_source(
            "spring_constant",
            "K_t",
            "N/m",
            K,
            u.spring_constant_stderr_N_per_m,
            -1.0 / K if K else 0.0,
            lambda k: -math.log(k),
        ),
        _ratio_source(
            "sensitivity",
            "C_t",
            "m/V",
            Ct,
            u.sensitivity_stderr_m_per_V,
            (m - 1.0) / Ct if Ct else 0.0,
            lambda c: (m - 1.0) * math.log(c),
        ),
        _ratio_source(
            size_name,
            size_label,
            size_unit,
            float(size_value),
            u.size_stderr,
            -float(dlnC_dsize),
            None if lnC_size is None else (lambda p: -lnC_size(p)),
        ),
        _ratio_source(
            "poisson_ratio",
            "nu",
            "",
            nu,
            u.poisson_ratio_stderr,
            2.0 * nu / (1.0 - nu**2),
            lambda v: -math.log(1.0 - v**2),
        ),
    )


def paraboloid_sources(
    tip: Tip, uncertainty: CalibrationUncertainty, calibration: Calibration | None = None
) -> tuple[Source, ...]:
    """Sources for the paraboloid (Hertz) tip: m = 3/2, C1 = 3 (1 - nu^2) / (4 sqrt R)."""
    return indenter_sources(
        m=1.5,
        size_name="tip_radius",
        size_label="R",
        size_unit="m",
        size_value=tip.radius_m,
        size_term=(-0.5 / tip.radius_m, lambda r: -0.5 * math.log(r)),
        poisson_ratio=tip.poisson_ratio,
        uncertainty=uncertainty,
        calibration=calibration,
    )


def cone_sources(
    half_angle_rad: float,
    poisson_ratio: float,
    uncertainty: CalibrationUncertainty,
    calibration: Calibration | None = None,
) -> tuple[Source, ...]:
    """Sources for a cone: m = 2, C = pi (1 - nu^2) / (2 tan alpha), size = alpha (rad)."""
    a = float(half_angle_rad)
    return indenter_sources(
        m=2.0,
        size_name="half_angle",
        size_label="alpha",
        size_unit="rad",
        size_value=a,
        size_term=(-1.0 / (math.sin(a) * math.cos(a)), lambda x: -math.log(math.tan(x))),
        poisson_ratio=poisson_ratio,
        uncertainty=uncertainty,
        calibration=calibration,
    )


def flat_punch_sources(
    radius_m: float,
    poisson_ratio: float,
    uncertainty: CalibrationUncertainty,
    calibration: Calibration | None = None,
) -> tuple[Source, ...]:
    """Sources for a flat punch: m = 1, C = (1 - nu^2) / (2 a), size = a (m); C_t drops out."""
    a = float(radius_m)
    return indenter_sources(
        m=1.0,
        size_name="punch_radius",
        size_label="a",
        size_unit="m",
        size_value=a,
        size_term=(-1.0 / a, lambda x: -math.log(x)),
        poisson_ratio=poisson_ratio,
        uncertainty=uncertainty,
        calibration=calibration,
    )


def indenter_calibration_sources(
    indenter: Any, uncertainty: CalibrationUncertainty, calibration: Calibration | None = None
) -> tuple[Source, ...]:
    """The calibration sources of an :class:`~nbvs_ros.core.model.indenter.Indenter` (or a Tip):
    ``uncertainty.size_stderr`` is the stderr of the chosen kind's size parameter - R (m)
    for the paraboloid, alpha (rad) for the cone, a (m) for the flat punch."""
    kind = getattr(indenter, "kind", "paraboloid")
    if kind == "cone":
        return cone_sources(
            math.radians(indenter.half_angle_deg),
            indenter.poisson_ratio,
            uncertainty,
            calibration,
        )
    if kind == "flat":
        return flat_punch_sources(
            indenter.punch_radius_m, indenter.poisson_ratio, uncertainty, calibration
        )
    return paraboloid_sources(indenter, uncertainty, calibration)
