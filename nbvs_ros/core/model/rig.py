"""Parameters of the measurement rig, with the paper's values as defaults.

Every quantity is SI.  These dataclasses are the single source of the rig's defaults: the
simulator, the analysis, the ROS parameter descriptors and ``config/*.yaml`` all derive from
them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from .indenter import POISSON_RATIO, TIP_RADIUS_M, Indenter
from .prony import PronySeries

#: Table II of the paper, "Average" column: J0, J1..J4 (1/Pa), tau1..tau4 (s).
TABLE_II_AVERAGE = PronySeries(
    J0_per_Pa=9.11e-6,
    J_per_Pa=(-2.37e-6, -1.51e-6, -1.53e-6, -2.08e-6),
    tau_s=(5.08e-5, 4.65e-4, 2.90e-3, 2.53e-2),
)

#: Table II, "Real Part" column (no J0 reported separately; the paper's J0 is shared).
TABLE_II_REAL = PronySeries(
    J0_per_Pa=9.11e-6,
    J_per_Pa=(-3.06e-6, -1.60e-6, -1.53e-6, -2.25e-6),
    tau_s=(3.55e-5, 4.73e-4, 3.13e-3, 2.43e-2),
)

#: Table II, "Imag. Part" column (J0 is not identifiable from the loss part: "NA").
TABLE_II_IMAG = PronySeries(
    J0_per_Pa=9.11e-6,
    J_per_Pa=(-1.68e-6, -1.42e-6, -1.54e-6, -1.91e-6),
    tau_s=(6.61e-5, 4.57e-4, 2.67e-3, 2.63e-2),
)


@dataclass(frozen=True)
class Calibration:
    """Cantilever calibration (Eq. 6-7).

    spring_constant_N_per_m: K_t, 0.065 N/m (thermal-noise calibration in the paper).
    sensitivity_m_per_V: C_t, 85 nm/V (deflection per photodiode volt).
    """

    spring_constant_N_per_m: float = 0.065
    sensitivity_m_per_V: float = 85e-9

    def __post_init__(self) -> None:
        if not self.spring_constant_N_per_m > 0:
            raise ValueError(f"spring constant must be > 0 N/m, got {self.spring_constant_N_per_m}")
        if not self.sensitivity_m_per_V > 0:
            raise ValueError(f"sensitivity must be > 0 m/V, got {self.sensitivity_m_per_V}")


@dataclass(frozen=True)
class Tip:
    """Spherical tip and sample Poisson ratio for Hertz contact (Eq. 9).

    The paper's indenter, kept as the short name of the paraboloid
    :class:`~nbvs_ros.core.model.indenter.Indenter` (``Tip(R, nu).indenter``); every computation
    goes through the indenter (:func:`as_indenter`), with the same numbers.
    """

    radius_m: float = TIP_RADIUS_M
    poisson_ratio: float = POISSON_RATIO

    def __post_init__(self) -> None:
        if not self.radius_m > 0:
            raise ValueError(f"tip radius must be > 0 m, got {self.radius_m}")
        if not -1.0 < self.poisson_ratio <= 0.5:
            raise ValueError(f"Poisson ratio must be in (-1, 0.5], got {self.poisson_ratio}")

    @property
    def C1_per_sqrt_m(self) -> float:
        """C1 = 3 (1 - nu^2) / (4 sqrt(R)) in m^-1/2 (Eq. 9)."""
        return 3.0 * (1.0 - self.poisson_ratio**2) / (4.0 * self.radius_m**0.5)

    @property
    def indenter(self) -> Indenter:
        """This tip as the paraboloid :class:`~nbvs_ros.core.model.indenter.Indenter`."""
        return Indenter.paraboloid(self.radius_m, self.poisson_ratio)


def as_indenter(tip: Indenter | Tip | None) -> Indenter:
    """The :class:`~nbvs_ros.core.model.indenter.Indenter` of ``tip`` (None: the paper's tip).

    Raises ValueError if ``tip`` is neither an Indenter nor a Tip.
    """
    if tip is None:
        return Indenter()
    if isinstance(tip, Indenter):
        return tip
    if isinstance(tip, Tip):
        return tip.indenter
    raise ValueError(f"tip must be an Indenter or a Tip, got {type(tip).__name__}")


@dataclass(frozen=True)
class Sampling:
    """Record timing: 50 kHz sample rate, 6 s record, 4.5 kHz trajectory cutoff."""

    sample_rate_Hz: float = 50_000.0
    duration_s: float = 6.0
    cutoff_Hz: float = 4_500.0

    def __post_init__(self) -> None:
        if not self.sample_rate_Hz > 0:
            raise ValueError(f"sample rate must be > 0 Hz, got {self.sample_rate_Hz}")
        if not self.duration_s > 0:
            raise ValueError(f"duration must be > 0 s, got {self.duration_s}")
        if not 0 < self.cutoff_Hz < self.sample_rate_Hz / 2:
            raise ValueError(
                f"cutoff {self.cutoff_Hz} Hz must lie in (0, Nyquist = "
                f"{self.sample_rate_Hz / 2} Hz); lower the cutoff or raise the sample rate"
            )

    @property
    def n_samples(self) -> int:
        return int(round(self.duration_s * self.sample_rate_Hz))


#: Room temperature (K): the default temperature of the cantilever's bath, in the simulated
#: lever's thermal motion and in the thermal tune's spring constant K = beta k_B T / (C_t^2 <V^2>).
ROOM_TEMPERATURE_K = 298.15

#: The rig's two sample positions: the sample under test and the hard reference the learned
#: input is replayed on (the paper's glass).
Surface = Literal["soft", "hard"]
SURFACES: tuple[str, ...] = ("soft", "hard")

#: The simulated rig's sample stage (one layout for xy_stage, sim_plant and nbvs sim-daq):
#: the soft sample at x = 0, the hard reference at x = 5 mm, the plant switching surfaces at
#: x = 2.5 mm, and a stage driven by an AO voltage at 1 mm/V (5 V on ao1 for the hard one).
STAGE_GAIN_M_PER_V = 1e-3
SOFT_X_M = 0.0
HARD_X_M = 5e-3
HARD_REFERENCE_FROM_X_M = 2.5e-3
#: The stage z (sample height) per AO volt of its z positioner (xy_stage's daq backend writes
#: it on ao2 of nbvs sim-daq): 10 um/V, +-100 um over +-10 V.
STAGE_Z_GAIN_M_PER_V = 10e-6
