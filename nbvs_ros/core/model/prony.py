"""Prony-series creep compliance model (paper Eq. 10-12).

Convention: J(t) = J0 + sum_i J_i exp(-t/tau_i) for t >= 0 (Eq. 10), so J0 is the fully
relaxed compliance J(inf) and J(0) = J0 + sum_i J_i is the instantaneous compliance; for a
creeping solid the J_i are negative.  The frequency-scaled complex compliance is

    jw J(jw) = J0 + sum_i J_i * jw tau_i / (1 + jw tau_i)          (Eq. 11 times jw)

with numpy's e^{-jwt} transform convention, so Im(jw J(jw)) < 0 when the J_i are negative
and the loss compliance is -Im.  Units: compliances in 1/Pa, times in s,
angular frequencies in rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class PronySeries:
    """Truncated Prony series J(t) = J0 + sum J_i exp(-t/tau_i) (Eq. 10).

    Attributes are SI: ``J0_per_Pa`` and ``J_per_Pa`` in 1/Pa, ``tau_s`` in s (ascending).
    Optional standard errors carry the same units.
    """

    J0_per_Pa: float
    J_per_Pa: tuple[float, ...]
    tau_s: tuple[float, ...]
    J0_stderr: float | None = None
    J_stderr: tuple[float, ...] | None = None
    tau_stderr: tuple[float, ...] | None = None
    extra: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        if len(self.J_per_Pa) != len(self.tau_s):
            raise ValueError(
                f"Prony series needs one tau per J_i: got {len(self.J_per_Pa)} J_i "
                f"and {len(self.tau_s)} tau_i"
            )
        if any(not np.isfinite(t) or t <= 0 for t in self.tau_s):
            raise ValueError(f"retardation times must be finite and > 0 s, got {self.tau_s}")

    @property
    def order(self) -> int:
        return len(self.tau_s)

    @property
    def J_instantaneous_per_Pa(self) -> float:
        """J(0) = J0 + sum J_i (1/Pa)."""
        return float(self.J0_per_Pa + sum(self.J_per_Pa))

    @property
    def J_relaxed_per_Pa(self) -> float:
        """J(inf) = J0 (1/Pa)."""
        return float(self.J0_per_Pa)

    @property
    def instantaneous_modulus_Pa(self) -> float:
        """E(0) = 1 / J(0) (Pa), as in the paper's Discussion."""
        return 1.0 / self.J_instantaneous_per_Pa

    @property
    def relaxed_modulus_Pa(self) -> float:
        """E(inf) = 1 / J(inf) = 1 / J0 (Pa)."""
        return 1.0 / self.J_relaxed_per_Pa

    def creep(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """Creep compliance J(t) (1/Pa) at times ``t_s`` >= 0 (Eq. 10)."""
        return creep_compliance(t_s, self.J0_per_Pa, self.J_per_Pa, self.tau_s)

    def scaled_complex(self, omega_rad_s: ArrayLike) -> NDArray[np.complex128]:
        """Frequency-scaled complex compliance jw J(jw) (1/Pa) at ``omega_rad_s``."""
        return frequency_scaled_compliance(omega_rad_s, self.J0_per_Pa, self.J_per_Pa, self.tau_s)

    def to_dict(self) -> dict:
        """JSON-friendly dict with the field names used by ``nbvs analyze --json``."""
        out = {
            "J0": self.J0_per_Pa,
            "J": list(self.J_per_Pa),
            "tau": list(self.tau_s),
        }
        if self.J0_stderr is not None:
            out["J0_stderr"] = self.J0_stderr
        if self.J_stderr is not None:
            out["J_stderr"] = list(self.J_stderr)
        if self.tau_stderr is not None:
            out["tau_stderr"] = list(self.tau_stderr)
        return out


def creep_time_grid(series: PronySeries, n_points: int = 200) -> NDArray[np.float64]:
    """Times (s) on which J(t) and E(t) are tabulated: 0, then ``n_points - 1`` log-spaced
    times from min(tau_i)/10 to 10 max(tau_i) (just 0 and 1 s for an order-0 series)."""
    tau = np.asarray(series.tau_s, dtype=float)
    t_lo, t_hi = (float(tau.min()) / 10.0, float(tau.max()) * 10.0) if tau.size else (0.1, 1.0)
    return np.r_[0.0, np.geomspace(t_lo, t_hi, max(2, n_points - 1))]


def creep_compliance(
    t_s: ArrayLike, J0: float, J: ArrayLike, tau_s: ArrayLike
) -> NDArray[np.float64]:
    """J(t) = J0 + sum_i J_i exp(-t/tau_i) for t >= 0, 0 for t < 0 (Eq. 10)."""
    t = np.asarray(t_s, dtype=float)
    Ji = np.asarray(J, dtype=float)
    ti = np.asarray(tau_s, dtype=float)
    tt = np.maximum(t, 0.0).ravel()
    val = J0 + np.sum(Ji[:, None] * np.exp(-tt[None, :] / ti[:, None]), axis=0)
    return np.where(t >= 0, val.reshape(t.shape), 0.0)


def frequency_scaled_compliance(
    omega_rad_s: ArrayLike, J0: float, J: ArrayLike, tau_s: ArrayLike
) -> NDArray[np.complex128]:
    """jw J(jw) = J0 + sum_i J_i jw tau_i / (1 + jw tau_i) (Eq. 11 multiplied by jw).

    This is the transform with kernel e^{-jwt} (numpy's rfft convention): the storage part
    is the real part and the loss part is the imaginary part, Im = sum J_i w tau_i/(1+w^2 tau_i^2)
    (negative when the J_i are negative).
    """
    w = np.asarray(omega_rad_s, dtype=float)
    Ji = np.asarray(J, dtype=float)
    ti = np.asarray(tau_s, dtype=float)
    jwt = 1j * w[..., None] * ti
    return J0 + np.sum(Ji * jwt / (1.0 + jwt), axis=-1)


def creep_band(
    series: PronySeries, covariance: NDArray[np.float64] | None, t_s: ArrayLike
) -> NDArray[np.float64] | None:
    """Delta-method standard error of the creep compliance J(t) of a fitted Prony series.

    With the parameter vector p = (J0, J_1..J_n, tau_1..tau_n) the gradient of Eq. 10 is
    dJ/dJ0 = 1, dJ/dJ_i = exp(-t/tau_i), dJ/dtau_i = J_i t / tau_i^2 exp(-t/tau_i), and
    sd(t) = sqrt(g(t)^T C g(t)).

    Parameters
    ----------
    series : PronySeries
        The fitted series (1/Pa, s).
    covariance : ndarray of float64 or None
        (2n + 1) x (2n + 1) covariance of p in that order (units of p squared).
    t_s : array_like
        Times (s).

    Returns
    -------
    ndarray of float64 or None
        Standard error of J(t) (1/Pa) at ``t_s``; None when ``covariance`` is None.
    """
    if covariance is None:
        return None
    t = np.asarray(t_s, dtype=float)
    J = np.asarray(series.J_per_Pa, dtype=float)
    tau = np.asarray(series.tau_s, dtype=float)
    e = np.exp(-t[:, None] / tau[None, :])
    g = np.concatenate([np.ones((t.size, 1)), e, J * t[:, None] / tau**2 * e], axis=1)
    var = np.einsum("ij,jk,ik->i", g, covariance, g)
    return np.sqrt(np.clip(var, 0.0, None))
