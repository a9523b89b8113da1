"""What is wired to the simulated board: amplifier -> piezo -> plant -> photodiode, and a loopback.

Per AO sample clock tick j the board's output x_i[j] (V at ``Dev1/ao<i>``) reaches the
analog inputs after the board latency L (``latency_samples``): every input at tick j sees
the output of tick j - L; before the generation began the outputs held their previous
values, so the chain is primed with L samples of those.  With u_i[j] = x_i[j - L]:

* ``ai0`` = photodiode volts of :class:`~nbvs_ros.core.physics.plant.PlantSimulator` driven by the
  piezo voltage g u_0 (g = ``amplifier_gain_V_per_V``, piezo V per AO V); the plant is
  strictly proper, so ai0[j] is its state before g u_0[j] acts;
* ``ai1`` = u_0[j] (a loopback of ao0, for the latency probe);
* ``ao1`` drives the stage x axis, x = s u_1 (s = ``stage_gain_m_per_V``): the tip is on the
  hard reference while x >= ``hard_x_m``, else on the soft sample.  Moving across the
  threshold retracts and re-approaches (:meth:`PlantSimulator.select_surface`).
* ``ao2`` drives the stage z (sample height), z = s_z u_2 (s_z = ``stage_z_gain_m_per_V``,
  default 10e-6 m/V like xy_stage's ``z_gain_m_per_v``): raising the sample by z moves the
  surface by z towards the tip, the piezo travel at first contact is the plant's
  ``surface_position_m`` (the rig's start gap) - z.  A z-only change does not reset the plant
  (time and creep go on).  It acts when the pin changes (an on-demand write: xy_stage's
  static ramp), not through the delay line (a z stage is far slower than a tick).
* every other input reads 0 V.

The plant runs per chunk of ticks (numba kernel), never per sample in Python, and only while
a sample clock ticks: between generations it is frozen (no time passes for it).  An AI task
on its own onboard clock (finite, not clocked by the AO) is a record of the plant at rest
(:meth:`SignalChain.record`): ao0 held, the record of
:func:`~nbvs_ros.core.physics.at_rest.record_at_rest` - the one model sim_plant's acquire
uses too: time passing for the plant at its own rate, sample-and-hold to the AI rate, the
runs' noise density, the free lever's thermal motion and, with ``at_rest.hamaker_constant_J``
> 0, the van der Waals pull and snap-in of a free tip; ai1 reads the held ao0.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ...core.model.rig import HARD_REFERENCE_FROM_X_M, STAGE_GAIN_M_PER_V, STAGE_Z_GAIN_M_PER_V
from ...core.physics.at_rest import AtRest, record_at_rest, surface_at
from ...core.physics.cantilever import Cantilever, thermal_photodiode_record
from ...core.physics.plant import PlantConfig, PlantSimulator, Surface, check_surface

#: defaults of the simulated rig's wiring
DEFAULT_AMPLIFIER_GAIN_V_PER_V = 15.0  # +-10 V AO -> +-150 V at the piezo
DEFAULT_LATENCY_SAMPLES = 3
DEFAULT_STAGE_GAIN_M_PER_V = (
    STAGE_GAIN_M_PER_V  # 1 mm per AO volt (core.model.rig: one stage layout)
)
DEFAULT_HARD_X_M = HARD_REFERENCE_FROM_X_M  # x >= 2.5 mm: the hard reference (xy_stage: 5 V)
DEFAULT_STAGE_Z_GAIN_M_PER_V = STAGE_Z_GAIN_M_PER_V  # 10 um/V: xy_stage's z_gain_m_per_v
#: AO channel of the stage z input
STAGE_Z_AO = 2


@dataclass(frozen=True)
class Wiring:
    """The simulated rig behind the board (SI units; see the module docstring)."""

    plant: PlantConfig = PlantConfig()
    amplifier_gain_V_per_V: float = DEFAULT_AMPLIFIER_GAIN_V_PER_V
    latency_samples: int = DEFAULT_LATENCY_SAMPLES
    stage_gain_m_per_V: float = DEFAULT_STAGE_GAIN_M_PER_V
    hard_x_m: float = DEFAULT_HARD_X_M
    reset_on_start: bool = False
    stage_z_gain_m_per_V: float = DEFAULT_STAGE_Z_GAIN_M_PER_V
    at_rest: AtRest = AtRest()

    def __post_init__(self) -> None:
        if not (np.isfinite(self.amplifier_gain_V_per_V) and self.amplifier_gain_V_per_V > 0):
            raise ValueError(f"amplifier gain must be > 0 V/V, got {self.amplifier_gain_V_per_V!r}")
        if not 0 <= self.latency_samples <= 100_000:
            raise ValueError(f"latency must be 0..100000 samples, got {self.latency_samples}")
        if not (np.isfinite(self.stage_gain_m_per_V) and self.stage_gain_m_per_V > 0):
            raise ValueError(f"stage gain must be > 0 m/V, got {self.stage_gain_m_per_V!r}")
        if not np.isfinite(self.hard_x_m):
            raise ValueError(f"hard_x_m must be finite (m), got {self.hard_x_m!r}")
        if not (np.isfinite(self.stage_z_gain_m_per_V) and self.stage_z_gain_m_per_V > 0):
            raise ValueError(f"stage z gain must be > 0 m/V, got {self.stage_z_gain_m_per_V!r}")

    def lever(self) -> Cantilever:
        """The free lever of the plant (its K_t) in the rig's medium and temperature."""
        return self.at_rest.lever(self.plant.calibration.spring_constant_N_per_m)

    def surface_at(self, ao1_V: float) -> Surface:
        """The surface under the tip at stage x = s * ao1 (hard from ``hard_x_m`` on)."""
        return surface_at(ao1_V * self.stage_gain_m_per_V, self.hard_x_m)


class SignalChain:
    """Streams AO ticks through the delay line and the plant; returns (ai0, ai1) per tick."""

    def __init__(self, wiring: Wiring) -> None:
        self.wiring = wiring
        self.plant = PlantSimulator(wiring.plant, wiring.surface_at(0.0))
        self._delay = np.zeros((2, wiring.latency_samples))
        self.last_photodiode_V = 0.0
        self.lever = wiring.lever()
        self.stage_z_m = 0.0

    def warm_up(self) -> None:
        """Compile (or load) the numba kernels now, not on the first streamed block."""
        PlantSimulator(replace(self.wiring.plant, noise_V_rms=0.0)).process(np.zeros(16))
        thermal_photodiode_record(self.lever, 1e-7, 1e5, 16, np.random.default_rng(0))

    def set_stage_z(self, ao2_V: float) -> None:
        """The stage z input changed: z = s_z * ao2 raises the surface (no reset)."""
        self.stage_z_m = float(ao2_V) * self.wiring.stage_z_gain_m_per_V
        self.plant.surface_position_m = self.wiring.plant.surface_position_m - self.stage_z_m

    def begin(self, rate_Hz: float, held_V: tuple[float, float]) -> None:
        """A generation starts at ``rate_Hz``; outputs held ``held_V`` (ao0, ao1) before it."""
        w = self.wiring
        if rate_Hz != self.plant.config.sample_rate_Hz:
            # the plant is discretised at the sample rate: a new rate is a new plant (at rest)
            cfg = replace(w.plant, sample_rate_Hz=float(rate_Hz))
            self.plant = PlantSimulator(cfg, check_surface(self.plant.surface))
            self.plant.surface_position_m = w.plant.surface_position_m - self.stage_z_m
        elif w.reset_on_start:
            self.plant.reset()
        self._delay = np.repeat(np.asarray(held_V, dtype=float)[:, None], w.latency_samples, 1)

    def feed(
        self, ao0_V: NDArray[np.float64], ao1_V: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The inputs (ai0 photodiode V, ai1 loopback V) at the ticks of these outputs."""
        n = ao0_V.size
        if n == 0:
            return np.zeros(0), np.zeros(0)
        L = self.wiring.latency_samples
        u = np.concatenate([self._delay, np.vstack([ao0_V, ao1_V])], axis=1)
        self._delay = u[:, n:].copy() if L else np.zeros((2, 0))
        u0, u1 = u[0, :n], u[1, :n]
        ai0 = np.empty(n)
        hard = u1 * self.wiring.stage_gain_m_per_V >= self.wiring.hard_x_m
        i = 0
        while i < n:
            cur = self.plant.surface == "hard"
            change = np.flatnonzero(hard[i:] != cur)
            j = n if change.size == 0 else i + int(change[0])
            if j > i:
                ai0[i:j] = self.plant.process(self.wiring.amplifier_gain_V_per_V * u0[i:j])
            if j < n:
                self.plant.select_surface("soft" if cur else "hard")
            i = j
        self.last_photodiode_V = float(ai0[-1])
        return ai0, u0.copy()

    def record(
        self, rate_Hz: float, n: int, held_V: tuple[float, float]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], bool]:
        """An AI record on its own clock: (ai0 photodiode V, ai1 loopback V, tip free).

        The outputs hold ``held_V`` (ao0, ao1) throughout; the stage x chooses the surface
        first (a move across the threshold retracts and re-approaches, as in :meth:`feed`);
        ai0 is :func:`~nbvs_ros.core.physics.at_rest.record_at_rest` of the piezo held at
        g ao0 (the plant at its own rate, sample-and-hold to the AI rate).
        """
        w, plant = self.wiring, self.plant
        surface = w.surface_at(held_V[1])
        if surface != plant.surface:
            plant.select_surface(surface)
        u = w.amplifier_gain_V_per_V * float(held_V[0])
        rec = record_at_rest(plant, u, rate_Hz, n, w.at_rest)
        self.last_photodiode_V = float(rec.photodiode_V[-1])
        return rec.photodiode_V, np.full(n, float(held_V[0])), rec.free
