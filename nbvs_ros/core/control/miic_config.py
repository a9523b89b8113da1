"""What a MIIC learner is set up with and what each of its steps reports.

:class:`MIICConfig` holds the band, the guards (hold, probe, clip), the DC rule, the stop rules
and the safety limits of :class:`~nbvs_ros.core.control.miic.MIICLearner`;
:class:`IterationReport` is what one update saw and did; :class:`MIICDivergedError` is raised
when the error grew two iterations in a row.  The algorithm is described in
:mod:`nbvs_ros.core.control.miic`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ...errors import NbvsError
from ..model.rig import Sampling
from .limits import Limits

_SAMPLING = Sampling()


# --------------------------------------------------------------------------------------------
# divergence
# --------------------------------------------------------------------------------------------


class MIICDivergedError(NbvsError, RuntimeError):
    """MIIC error grew two iterations in a row; ``report`` and ``history`` tell the story."""

    def __init__(self, message: str, report: IterationReport, history: list[IterationReport]):
        super().__init__(message)
        self.report = report
        self.history = list(history)


@dataclass(frozen=True)
class MIICConfig:
    """Settings of :class:`MIICLearner`.

    cutoff_Hz, sample_rate_Hz: band limit of the update and record rate (Hz).
    ratio_min, ratio_max: clip of |z_d / z_{k-1}| per bin (phase kept), default [0.2, 5].
    noise_floor_factor: hold a bin where |z_{k-1}| <= factor x out-of-band noise floor.
    max_noise_probes: consecutive clipped steps a noise-dominated bin may take before it is
        held (0 = always hold: a noise-dominated bin keeps u_{k-1}).
    max_iterations: number of updates after which the learner stops (stop_reason
        'max_iterations').
    target_e2_percent: converged when the convergence metric (by default the AC-part E2)
        falls to or below this (%).
    min_relative_improvement: converged ('stalled') when the metric improves by less than this
        fraction from one iteration to the next (noise / hysteresis plateau).
    convergence_metric: 'e2_ac' (default: E2 of the AC part, ||z - z_d||_2 / ||z_d -
        mean(z_d)||_2, the figure comparable with the paper's Table I) or 'e2' (whole signal,
        ||z - z_d||_2 / ||z_d||_2, diluted by the preload, ~6x for 0.5 nN rms on 3 nN).  Both
        have the same numerator, so the stall and divergence rules (relative changes) and the
        best input do not depend on the choice; only the target does.
    divergence_growth: a relative increase larger than this counts as "growing"; growing two
        iterations in a row is divergence.
    divergence_floor_percent: growth below this metric level (%) is round-off, never divergence.
    raise_on_divergence: raise :class:`MIICDivergedError` (else only flag the report).
    dc_mode: 'ratio' (Eq. 1 at DC), 'secant', or 'auto' (secant when a static gain is known and
        the implied contact offset |u_dc - z_dc / g| exceeds dc_offset_threshold x |u_dc|).
    dc_offset_threshold: see dc_mode.
    limits: if set, every released u_k is checked (voltage, slew) and its predicted force too.
    """

    cutoff_Hz: float = _SAMPLING.cutoff_Hz
    sample_rate_Hz: float = _SAMPLING.sample_rate_Hz
    ratio_min: float = 0.2
    ratio_max: float = 5.0
    noise_floor_factor: float = 3.0
    max_noise_probes: int = 2
    max_iterations: int = 10
    target_e2_percent: float = 0.5
    min_relative_improvement: float = 0.05
    convergence_metric: str = "e2_ac"
    divergence_growth: float = 0.01
    divergence_floor_percent: float = 1e-6
    raise_on_divergence: bool = True
    dc_mode: str = "auto"
    dc_offset_threshold: float = 0.05
    limits: Limits | None = None

    def __post_init__(self) -> None:
        if not self.sample_rate_Hz > 0:
            raise ValueError(f"sample_rate_Hz = {self.sample_rate_Hz:g} Hz must be > 0")
        if not 0 < self.cutoff_Hz < self.sample_rate_Hz / 2:
            nyquist = self.sample_rate_Hz / 2
            raise ValueError(
                f"cutoff_Hz = {self.cutoff_Hz:g} Hz is out of range (0, {nyquist:g}) Hz "
                "(Nyquist); lower cutoff_Hz or raise sample_rate_Hz"
            )
        if not 0 < self.ratio_min <= 1 <= self.ratio_max:
            raise ValueError(
                f"ratio clip [{self.ratio_min:g}, {self.ratio_max:g}] must satisfy 0 < ratio_min "
                "<= 1 <= ratio_max; e.g. [0.2, 5]"
            )
        if not self.noise_floor_factor >= 0:
            raise ValueError(f"noise_floor_factor = {self.noise_floor_factor:g} must be >= 0")
        if self.max_noise_probes < 0:
            raise ValueError(f"max_noise_probes = {self.max_noise_probes} must be >= 0")
        if self.max_iterations < 1:
            raise ValueError(f"max_iterations = {self.max_iterations} must be >= 1")
        if self.convergence_metric not in ("e2", "e2_ac"):
            raise ValueError(
                f"convergence_metric = {self.convergence_metric!r} is not one of 'e2', 'e2_ac'"
            )
        if self.dc_mode not in ("ratio", "secant", "auto"):
            raise ValueError(f"dc_mode = {self.dc_mode!r} is not one of 'ratio', 'secant', 'auto'")
        if not self.divergence_growth >= 0:
            raise ValueError(f"divergence_growth = {self.divergence_growth:g} must be >= 0")


@dataclass(frozen=True)
class IterationReport:
    """What one MIIC update saw and did.

    iteration: index k-1 of the measured run whose output z_{k-1} was scored (0 = the run of
        u_0); the update produced u_k.
    e2_percent, einf_percent: whole-signal errors of z_{k-1} (%, relative to z_d with its
        preload; diluted), see :class:`nbvs_ros.core.control.tracking.TrackingErrors`.
    e2_ac_percent, einf_ac_percent: AC-part errors of z_{k-1} (%, relative to z_d - mean(z_d);
        the headline figures, comparable with the paper's Table I).
    in_band_bins: rfft bins in (0, cutoff].
    held_bins: in-band bins held at u_{k-1} (|z_{k-1}| within the noise floor).
    probed_bins: noise-dominated bins that took a clipped ratio step instead (see module doc).
    clipped_high_bins, clipped_low_bins: bins whose |z_d / z_{k-1}| was clipped to ratio_max /
        ratio_min (phase kept).
    zero_desired_bins: in-band bins where z_d is zero (u set to 0, the exact inverse).
    dc_step: 'ratio' or 'secant' (how DC was updated).
    noise_rms: noise rms estimated from the out-of-band spectrum (output units, e.g. N).
    predicted_e2_floor_percent: Theorem-1-based E2 plateau for that noise (whole-signal E2).
    converged, diverged: flags; stop_reason: '', 'target', 'stalled', 'max_iterations',
        'diverged'.
    predicted_e2_ac_floor_percent: the same plateau as an AC-part E2 (%).
    """

    iteration: int
    e2_percent: float
    einf_percent: float
    e2_ac_percent: float
    einf_ac_percent: float
    in_band_bins: int
    held_bins: int
    probed_bins: int
    clipped_high_bins: int
    clipped_low_bins: int
    zero_desired_bins: int
    dc_step: str
    noise_rms: float
    predicted_e2_floor_percent: float
    converged: bool = False
    diverged: bool = False
    stop_reason: str = ""
    predicted_e2_ac_floor_percent: float = math.nan

    @property
    def guarded_bins(self) -> int:
        """Held plus clipped bins."""
        return self.held_bins + self.clipped_high_bins + self.clipped_low_bins

    @property
    def stop(self) -> bool:
        """True when the learning loop should end."""
        return bool(self.stop_reason)
