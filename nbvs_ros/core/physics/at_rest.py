"""The photodiode record of a lever at rest: the drive held, the plant run for the record's time.

Both simulated rigs serve it - sim_plant's ``/nbvs/rig/acquire`` and the simulated NI-DAQmx
board's finite AI task on its own clock (``nbvs sim-daq``) - through :func:`record_at_rest`,
so they show the same physics:

* the drive held at ``drive_V``; the plant (:class:`~nbvs_ros.core.physics.plant.
  PlantSimulator`) runs at its own rate f_p for the record's n / f_AI seconds: one held
  sample first (the plant is strictly proper: sample 0 of the record then shows the state
  after the last stage move, not before it), then ceil(n f_p / f_AI) samples; AI sample i
  shows plant sample floor(i f_p / f_AI) (sample and hold);
* the photodiode's white noise at the density of a run: rms ``noise_V_rms`` sqrt(f_AI / f_p);
* while no plant sample of the record is in contact (a free tip): the static sphere-plane
  van der Waals pull of the surface (:func:`~nbvs_ros.core.physics.cantilever.
  van_der_waals_deflection_m`, Hamaker constant H, the tip radius R of the plant's
  indenter, the lever K_t) at the base-level gap g = surface position - z_piezo; inside the
  snap-in distance the tip jumps to the surface (deflection -g) and counts as in contact;
* while free and not snapped in: the lever's thermal motion
  (:func:`~nbvs_ros.core.physics.cantilever.thermal_photodiode_record` of the lever K_t in
  its medium, :class:`AtRest`).

:class:`AcquireLimits` bounds what a rig node records (the most samples, the highest rate).
:func:`surface_at` is the sample holder's layout both simulated rigs follow: the hard
reference from stage x >= ``hard_reference_x_m``, the soft sample below.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..model.rig import HARD_REFERENCE_FROM_X_M, SOFT_X_M
from .cantilever import Cantilever, thermal_photodiode_record, van_der_waals_deflection_m
from .plant import PlantSimulator, Surface

__all__ = [
    "AcquireLimits",
    "AtRest",
    "AtRestRecord",
    "plant_samples",
    "record_at_rest",
    "surface_at",
]

_LEVER = Cantilever()  # the free lever's defaults (f0, Q, T)

#: Plant samples simulated per call while recording (bounds the memory of a long record).
CHUNK_SAMPLES = 1 << 16


def surface_at(x_m: float, hard_reference_x_m: float = HARD_REFERENCE_FROM_X_M) -> Surface:
    """The surface under the tip at stage x = ``x_m`` (m): 'hard' from ``hard_reference_x_m``
    on (the sample holder's layout), else 'soft'."""
    return "hard" if x_m >= hard_reference_x_m else "soft"


#: The surface under the tip before any stage position is known: the stage's soft place.
HOME_SURFACE: Surface = surface_at(SOFT_X_M)


@dataclass(frozen=True)
class AtRest:
    """The lever at rest and the surface's pull on it (SI), beyond the plant's own fields.

    Parameters
    ----------
    cantilever_resonance_Hz : float
        First flexural resonance f0 of the free lever (Hz), > 0 (its thermal motion).
    cantilever_quality_factor : float
        Quality factor Q of that mode in the medium, > 0.
    temperature_K : float
        Temperature T of the lever (K), > 0.
    hamaker_constant_J : float
        Hamaker constant H of tip and surface (J), in [0, 1e-17]: the static van der Waals
        pull of a free tip; 0 = none.

    Raises
    ------
    ValueError
        One line naming the field and the fix.
    """

    cantilever_resonance_Hz: float = _LEVER.resonance_Hz
    cantilever_quality_factor: float = _LEVER.quality_factor
    temperature_K: float = _LEVER.temperature_K
    hamaker_constant_J: float = 0.0

    def __post_init__(self) -> None:
        h = self.hamaker_constant_J
        if isinstance(h, bool) or not (isinstance(h, int | float) and 0.0 <= h <= 1e-17):
            raise ValueError(
                f"hamaker_constant_J = {h!r} must lie in [0, 1e-17] J (attractive; typical "
                "1e-20 .. 1e-19 J, 0 = no van der Waals pull)"
            )
        self.lever(_LEVER.spring_constant_N_per_m)  # f0, Q, T checked by core (one line)

    def lever(self, spring_constant_N_per_m: float) -> Cantilever:
        """The free lever of stiffness K_t (N/m) in this medium and temperature."""
        return Cantilever(
            spring_constant_N_per_m,
            resonance_Hz=self.cantilever_resonance_Hz,
            quality_factor=self.cantilever_quality_factor,
            temperature_K=self.temperature_K,
        )


@dataclass(frozen=True)
class AcquireLimits:
    """The largest photodiode record a rig node serves between runs.

    Parameters
    ----------
    max_acquire_samples : int
        Most samples of one record (for a simulated rig also the most plant samples it
        simulates for one record), >= 1.
    max_acquire_rate_Hz : float
        Highest sample rate of a record (Hz), > 0: the photodiode ADC's (a DAQ's AI
        single-channel rate).
    """

    max_acquire_samples: int = 2_000_000
    max_acquire_rate_Hz: float = 2e6


@dataclass(frozen=True, eq=False)
class AtRestRecord:
    """What :func:`record_at_rest` returns.

    Attributes
    ----------
    photodiode_V : ndarray, shape (n,)
        The record (V).
    free : bool
        No plant sample of the record was in contact.
    in_contact : bool
        The tip is in contact at the record's end (a contact force, or snapped in).
    snapped_in : bool
        Free, but inside the van der Waals snap-in distance: pulled onto the surface.
    gap_m : float
        Base-level tip-surface gap g = surface position - z_piezo at the end (m).
    """

    photodiode_V: NDArray[np.float64]
    free: bool
    in_contact: bool
    snapped_in: bool
    gap_m: float

    def describe(self) -> str:
        """'free', 'in contact' or 'snapped in (gap ... m)': the tip's state, for a log line."""
        if self.snapped_in:
            return f"snapped in (gap {self.gap_m:.4g} m)"
        return "in contact" if self.in_contact else "free"


def plant_samples(n_samples: int, sample_rate_Hz: float, plant_rate_Hz: float) -> int:
    """Plant samples a record of ``n_samples`` at ``sample_rate_Hz`` simulates (after the
    held one): ceil(n f_p / f_AI), at least 1."""
    return max(1, math.ceil(n_samples * plant_rate_Hz / sample_rate_Hz))


def record_at_rest(
    plant: PlantSimulator,
    drive_V: float,
    sample_rate_Hz: float,
    n_samples: int,
    at_rest: AtRest,
) -> AtRestRecord:
    """The photodiode record of ``n_samples`` at ``sample_rate_Hz`` with the drive held.

    See the module docstring for the physics.  The plant's state advances by the record's
    duration (time passes for the rig); the noise, thermal motion and plant noise come from
    ``plant.rng``.

    Parameters
    ----------
    plant : PlantSimulator
        The simulated rig, on the surface and at the surface position it is at.
    drive_V : float
        The held drive (V at the piezo).
    sample_rate_Hz : float
        Record rate f_AI (Hz), > 0.
    n_samples : int
        Record length n, >= 1.
    at_rest : AtRest
        The lever's f0, Q, T and the Hamaker constant.

    Returns
    -------
    AtRestRecord
        The record (V) and the tip's state.
    """
    if not (math.isfinite(sample_rate_Hz) and sample_rate_Hz > 0):
        raise ValueError(f"sample_rate_Hz = {sample_rate_Hz!r} must be a finite rate > 0 Hz")
    n = int(n_samples)
    if n < 1:
        raise ValueError(f"n_samples = {n_samples!r} must be >= 1")
    cfg = plant.config
    fs = cfg.sample_rate_Hz
    plant_n = plant_samples(n, sample_rate_Hz, fs)
    # Sample and hold: record sample i shows plant sample floor(i f_p / f_AI).
    idx = np.minimum((np.arange(n) * (fs / sample_rate_Hz)).astype(np.int64), plant_n - 1)
    deflection_m = np.empty(n)
    plant.process(np.full(1, drive_V))  # strictly proper: the state after the last move
    free, z_piezo_m, end_force_N = True, 0.0, 0.0
    for start in range(0, plant_n, CHUNK_SAMPLES):
        m = min(CHUNK_SAMPLES, plant_n - start)
        blk = plant.process(np.full(m, drive_V), return_internals=True)
        lo, hi = np.searchsorted(idx, (start, start + m))
        deflection_m[lo:hi] = blk.deflection_m[idx[lo:hi] - start]
        free = free and not bool(np.any(blk.force_N > 0))
        z_piezo_m, end_force_N = float(blk.z_piezo_m[-1]), float(blk.force_N[-1])
    gap_m = plant.surface_position_m - z_piezo_m
    snapped = False
    if free and at_rest.hamaker_constant_J > 0:
        pull_m = None
        if gap_m > 0:
            pull_m = van_der_waals_deflection_m(
                gap_m,
                at_rest.hamaker_constant_J,
                cfg.tip.radius_m,
                cfg.calibration.spring_constant_N_per_m,
            )
        snapped = pull_m is None
        # snapped in: the lever is pulled down until the tip touches the surface
        deflection_m += -max(gap_m, 0.0) if pull_m is None else pull_m
    c_t = cfg.calibration.sensitivity_m_per_V
    volts = deflection_m / c_t
    if free and not snapped:
        lever = at_rest.lever(cfg.calibration.spring_constant_N_per_m)
        volts = volts + thermal_photodiode_record(lever, c_t, sample_rate_Hz, n, plant.rng)
    noise_V = cfg.noise_V_rms * math.sqrt(sample_rate_Hz / fs)
    if noise_V > 0:
        volts = volts + noise_V * plant.rng.standard_normal(n)
    return AtRestRecord(volts, free, end_force_N > 0 or snapped, snapped, gap_m)
