"""The thermal tune: a free lever's noise record, its SHO fit, the spring constant K_t.

No ROS: the rig comes in as ``acquire(label, sample_rate_Hz, n_samples) -> record_V``.

The tip must be withdrawn (a lever in contact has no free resonance).  A record of
``duration_s`` at ``sample_rate_Hz``, its Welch PSD, an SHO + white-floor fit and
K_t = beta k_B T / (C_t^2 <V^2>), beta = 0.8174 for mode 1 read through a static InvOLS
(:mod:`nbvs_ros.core.calibration.thermal`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..model.rig import ROOM_TEMPERATURE_K
from .probe import ProbeError

if TYPE_CHECKING:
    from ..calibration.thermal import SpringConstant, ThermalFit

__all__ = [
    "SENSITIVITY_RANGE_M_PER_V",
    "Acquire",
    "ThermalTuneConfig",
    "ThermalTuneResult",
    "check_sensitivity",
    "thermal_tune",
]

#: ``acquire(label, sample_rate_Hz, n_samples) -> record_V``: one photodiode record (V).
Acquire = Callable[[str, float, int], NDArray[np.float64]]
#: The sensitivities a thermal tune accepts (m/V): the deflection_sensor's range.
SENSITIVITY_RANGE_M_PER_V = (1e-12, 1e-3)
#: The temperatures a thermal tune accepts (K).
TEMPERATURE_RANGE_K = (1.0, 1000.0)


@dataclass(frozen=True)
class ThermalTuneConfig:
    """Settings of a thermal tune (SI); invalid ones are refused on construction.

    Attributes
    ----------
    sample_rate_Hz : float
        Rate of the noise record (Hz), 250 kHz (well above a 30 kHz resonance).
    duration_s : float
        Length of the record (s), 2 s.
    block_samples : int
        Samples per published block of the record (how a node publishes it), 50 000.
    temperature_K : float
        Temperature of the lever (K), the simulated lever's 298.15 K; in [1, 1000] K.
    temperature_stderr_K : float
        Its standard error (K), 0.5 K.

    Raises
    ------
    ProbeError
        A temperature out of range, a negative stderr, a non-positive rate or duration.
    """

    sample_rate_Hz: float = 250e3
    duration_s: float = 2.0
    block_samples: int = 50_000
    temperature_K: float = ROOM_TEMPERATURE_K  # Cantilever.temperature_K's
    temperature_stderr_K: float = 0.5

    def __post_init__(self) -> None:
        T = self.temperature_K
        lo, hi = TEMPERATURE_RANGE_K
        if not (math.isfinite(T) and lo <= T <= hi):
            raise ProbeError(f"thermal_tune temperature_k = {T!r} must lie in [1, 1000] K")
        s = self.temperature_stderr_K
        if not (math.isfinite(s) and s >= 0):
            raise ProbeError(f"thermal_tune temperature_stderr_k = {s!r} must be >= 0 K")
        for name, v in (("sample_rate_hz", self.sample_rate_Hz), ("duration_s", self.duration_s)):
            if not (math.isfinite(v) and v > 0):
                raise ProbeError(f"thermal_tune {name} = {v!r} must be finite and > 0")

    @property
    def n_samples(self) -> int:
        """Samples of the record."""
        return int(round(self.duration_s * self.sample_rate_Hz))

    def with_goal(self, temperature_K: float = 0.0) -> ThermalTuneConfig:
        """This config with a goal's temperature (0 = keep this one's); refused as on
        construction."""
        return replace(self, temperature_K=temperature_K or self.temperature_K)


@dataclass(frozen=True)
class ThermalTuneResult:
    """A thermal tune's fit and spring constant, with what went into them (SI)."""

    fit: ThermalFit
    spring: SpringConstant
    n_averages: float
    config: ThermalTuneConfig
    sensitivity_m_per_V: float
    sensitivity_stderr_m_per_V: float

    def details(self) -> dict[str, Any]:
        """The fit's details, SI-named (for a JSON record of the calibration)."""
        fit, k = self.fit, self.spring
        return {
            "band_Hz": list(fit.band_Hz),
            "n_bins": fit.n_bins,
            "floor_V2_per_Hz": fit.floor_V2_per_Hz,
            "amplitude_V2_per_Hz": fit.amplitude_V2_per_Hz,
            "mean_square_V2": fit.mean_square_V2,
            "mean_square_stderr_V2": fit.mean_square_stderr_V2,
            "n_averages": float(self.n_averages),
            "sample_rate_Hz": self.config.sample_rate_Hz,
            "n_samples": self.config.n_samples,
            "relative_stderr_fit": k.relative_stderr_fit,
            "relative_stderr_sensitivity": k.relative_stderr_sensitivity,
            "relative_stderr_temperature": k.relative_stderr_temperature,
            "temperature_stderr_K": self.config.temperature_stderr_K,
        }

    def summary(self, nominal_N_per_m: float) -> str:
        """One line: K_t, f0, Q, the fit's reduced chi^2 and the K_t held before (N/m)."""
        k, fit = self.spring, self.fit
        return (
            f"K_t = {k.spring_constant_N_per_m:.5g} +- {k.stderr_N_per_m:.2g} N/m "
            f"(f0 {fit.resonance_Hz / 1e3:.4g} kHz, Q {fit.quality_factor:.3g}, reduced chi2 "
            f"{fit.reduced_chi2:.2f}; the sensor held {nominal_N_per_m:.4g} N/m)"
        )


def check_sensitivity(sensitivity_m_per_V: float, stderr_m_per_V: float) -> None:
    """:class:`ProbeError` unless C_t (m/V) lies in :data:`SENSITIVITY_RANGE_M_PER_V` and its
    stderr (m/V) is finite and >= 0."""
    C, sC = sensitivity_m_per_V, stderr_m_per_V
    if not (math.isfinite(C) and C > 0 and math.isfinite(sC) and sC >= 0):
        raise ProbeError(
            f"thermal_tune sensitivity {C!r} m/V (stderr {sC!r}) must be > 0 (stderr >= 0)"
        )
    lo, hi = SENSITIVITY_RANGE_M_PER_V
    if not lo <= C <= hi:
        raise ProbeError(
            f"thermal_tune sensitivity {C!r} m/V is outside [{lo:g}, {hi:g}] m/V (the "
            "deflection_sensor's range); give the C_t of a force curve in m/V"
        )


def thermal_tune(
    acquire: Acquire,
    sensitivity: tuple[float, float],
    config: ThermalTuneConfig | None = None,
    *,
    in_contact: bool = False,
    feedback: Callable[[str, float], None] | None = None,
) -> ThermalTuneResult:
    """Record the free lever's thermal noise and turn it into K_t.

    Parameters
    ----------
    acquire : callable
        ``acquire(label, sample_rate_Hz, n_samples) -> record_V``: the photodiode record (V).
    sensitivity : tuple of float
        (C_t, its standard error) in m/V: the static InvOLS the record is read through.
    config : ThermalTuneConfig, optional
        Settings; default ``ThermalTuneConfig()``.
    in_contact : bool, optional
        The tip touches the surface: refused (withdraw first).
    feedback : callable, optional
        ``feedback(stage, fraction_done)``: "recording" at 0, "fitting" at 0.5.

    Returns
    -------
    ThermalTuneResult

    Raises
    ------
    ProbeError
        In contact, a sensitivity out of range, a record or fit that gives no K_t.
    """
    cfg = config or ThermalTuneConfig()
    if in_contact:
        raise ProbeError(
            "the tip is in contact (after an approach): withdraw before a thermal tune"
        )
    C, sC = sensitivity
    check_sensitivity(C, sC)
    if feedback is not None:
        feedback("recording", 0.0)
    v = acquire("thermal", cfg.sample_rate_Hz, cfg.n_samples)
    if feedback is not None:
        feedback("fitting", 0.5)
    # Deliberately lazy: the fit's scipy.signal/.stats/.ndimage and numba cost 1.2 s of CPU
    # at every probe_controller start (2.1 s -> 0.9 s), and only a thermal tune needs them.
    from ..calibration.thermal import (  # noqa: PLC0415
        ThermalFitError,
        fit_sho,
        spring_constant,
        thermal_psd,
    )

    try:
        f, psd, n_avg = thermal_psd(v, cfg.sample_rate_Hz)
        fit = fit_sho(f, psd, n_avg)
        k = spring_constant(fit, C, sC, cfg.temperature_K, cfg.temperature_stderr_K)
    except ThermalFitError as exc:
        raise ProbeError(f"thermal tune fit failed: {exc}") from None
    return ThermalTuneResult(fit, k, float(n_avg), cfg, float(C), float(sC))
