"""Simulated SPM plant: the physics of the paper's rig, without ROS.

Signal chain per drive sample u (V, zero-order hold at ``sample_rate_Hz``):

1. Prandtl-Ishlinskii hysteresis v = PI[u] (:mod:`.hysteresis`), rate independent.
2. z dynamics z_p = G(s) v, DC 10 nm/V, exact ZOH at M internal substeps (:mod:`.zdynamics`);
   z_p > 0 moves the cantilever base toward the sample.
3. Contact, solved at every substep, base travel delta = z_p - ``surface_position_m``:
   hard reference: springs in series, the lever (K_t) on the reference's contact stiffness
   k_h (``hard_reference_stiffness_N_per_m``, default inf = rigid), P = K_t d = k_h h with
   delta = d + h, i.e. d = max(delta, 0) k_h / (K_t + k_h) and h = P / k_h (h = 0 when
   rigid); soft sample: delta = d + h, P = k d and the
   Lee-Radok viscoelastic contact law of the indenter, h^m = C int J(t-s) dP(s) (Eq. 9-10,
   :mod:`.contact`; m = 3/2 and C = C1 for the paper's spherical tip, m = 2 for a cone, m = 1
   for a flat punch, :mod:`.indenter`).  Cantilever quasi-static.
4. Photodiode V = d / C_t + white Gaussian noise (``noise_V_rms``), the inverse of Eq. 6-7.

Output sample k is the state at t_k, before u[k] acts (the DAQ samples the photodiode as it
updates the DAC), so the plant is strictly proper: one sample of pure delay.  Internal
substeps M >= 8 are recommended: the Lee-Radok recursion treats P as linear over a substep,
and M = 1 at 50 kHz costs ~2.6 % modulus error near 4.5 kHz (M < 8 is accepted for studies).

The per-sample loop runs in numba (:mod:`._kernels`); all state is carried across
:meth:`PlantSimulator.process` calls so that feeding a run in blocks is bit-identical to one
call, noise included (the numpy Generator draws sequentially).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, cast, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model.indenter import Indenter
from ..model.prony import PronySeries
from ..model.rig import SURFACES, TABLE_II_AVERAGE, Calibration, Sampling, Surface, Tip, as_indenter
from ..model.waveform import ComposedRun, compose_run, validate_waveform
from ._kernels import N_ST, plant_block
from .contact import prony_step_coefficients
from .hysteresis import HysteresisParams
from .zdynamics import ZDynamics

#: Record timing defaults; the single source is :mod:`nbvs_ros.core.model.rig`.
_SAMPLING = Sampling()


def check_surface(surface: str) -> Surface:
    """Validate a surface name and narrow it to :data:`Surface` ('soft' or 'hard').

    Raises
    ------
    ValueError
        If ``surface`` is not one of :data:`SURFACES`.
    """
    if surface not in SURFACES:
        raise ValueError(f"surface must be one of {SURFACES}, got {surface!r}")
    return cast(Surface, surface)


@dataclass(frozen=True)
class PlantConfig:
    """All plant parameters (SI), defaults = the paper's rig.

    sample_rate_Hz: DAC/ADC rate (50 kHz).  oversampling: internal substeps M per sample
    (default 8, allowed 1..1024).  hysteresis: PI operator.  z_dynamics: modal G(s).
    calibration: K_t = 0.065 N/m, C_t = 85 nm/V.  tip: the indenter
    (:class:`~nbvs_ros.core.model.indenter.Indenter`, default the paraboloid R = 57 nm, nu = 0.5; a
    :class:`~nbvs_ros.core.model.rig.Tip` is accepted and stored as its paraboloid indenter).
    prony: creep compliance of the soft sample (Table II average).  noise_V_rms: photodiode
    noise (0.5 mV).  surface_position_m: z_p at first contact (0).  seed: noise seed
    (None = fresh entropy).  hard_reference_stiffness_N_per_m: contact stiffness k_h of the
    hard reference (N/m, > 0; default ``inf``: ideally rigid, as the paper assumes).  The
    lever and the reference are springs in series, so a static base travel delta > 0 on the
    hard reference gives

        d = k_h / (K_t + k_h) * delta,    P = K_t d,    h = P / k_h = delta - d.
    """

    sample_rate_Hz: float = _SAMPLING.sample_rate_Hz
    oversampling: int = 8
    hysteresis: HysteresisParams = field(default_factory=HysteresisParams)
    z_dynamics: ZDynamics = field(default_factory=ZDynamics)
    calibration: Calibration = field(default_factory=Calibration)
    tip: Indenter = field(default_factory=Indenter)
    prony: PronySeries = TABLE_II_AVERAGE
    noise_V_rms: float = 0.5e-3
    surface_position_m: float = 0.0
    seed: int | None = 0
    hard_reference_stiffness_N_per_m: float = math.inf

    def __post_init__(self) -> None:
        if not (np.isfinite(self.sample_rate_Hz) and 0 < self.sample_rate_Hz <= 100e6):
            raise ValueError(f"sample_rate_Hz must lie in (0, 1e8] Hz, got {self.sample_rate_Hz}")
        if (
            isinstance(self.oversampling, bool)
            or not isinstance(self.oversampling, (int, np.integer))
            or not 1 <= self.oversampling <= 1024
        ):
            raise ValueError(
                f"oversampling must be an integer in [1, 1024] (8 or more recommended), "
                f"got {self.oversampling!r}"
            )
        if not (np.isfinite(self.noise_V_rms) and self.noise_V_rms >= 0):
            raise ValueError(f"noise_V_rms must be finite and >= 0 V, got {self.noise_V_rms}")
        if not np.isfinite(self.surface_position_m):
            raise ValueError(
                f"surface_position_m must be finite (m), got {self.surface_position_m}"
            )
        k_h = self.hard_reference_stiffness_N_per_m
        if isinstance(k_h, bool) or not (
            isinstance(k_h, (int, float, np.floating)) and not math.isnan(k_h) and k_h > 0
        ):
            raise ValueError(
                f"hard_reference_stiffness_N_per_m must be > 0 N/m (inf = rigid), got {k_h!r}"
            )
        if self.seed is not None and (
            isinstance(self.seed, bool)
            or not isinstance(self.seed, (int, np.integer))
            or self.seed < 0
        ):
            raise ValueError(f"seed must be None or an integer >= 0, got {self.seed!r}")
        if isinstance(self.tip, Tip):
            object.__setattr__(self, "tip", as_indenter(self.tip))
        for name, typ in (
            ("hysteresis", HysteresisParams),
            ("z_dynamics", ZDynamics),
            ("calibration", Calibration),
            ("tip", Indenter),
            ("prony", PronySeries),
        ):
            if not isinstance(getattr(self, name), typ):
                raise ValueError(
                    f"{name} must be a {typ.__name__}, got {type(getattr(self, name)).__name__}"
                )
        p = self.prony
        if not (np.isfinite(p.J0_per_Pa) and p.J0_per_Pa > 0):
            raise ValueError(f"prony J0 must be finite and > 0 1/Pa, got {p.J0_per_Pa}")
        if not p.J_instantaneous_per_Pa > 0:
            raise ValueError(
                f"prony J(0) = J0 + sum J_i must be > 0 1/Pa, got {p.J_instantaneous_per_Pa}"
            )

    @property
    def dt_s(self) -> float:
        """Sample period (s)."""
        return 1.0 / self.sample_rate_Hz

    @property
    def substep_s(self) -> float:
        """Internal substep dt / M (s)."""
        return 1.0 / (self.sample_rate_Hz * self.oversampling)

    @property
    def hard_reference_compliance_m_per_N(self) -> float:
        """c_h = 1 / k_h (m/N); 0 for the rigid reference."""
        return 1.0 / float(self.hard_reference_stiffness_N_per_m)


@dataclass(frozen=True, eq=False)
class PlantBlock:
    """Plant output per input sample: photodiode volts (noisy) and noise-free internals (SI)."""

    photodiode_V: NDArray[np.float64]
    z_piezo_m: NDArray[np.float64]
    deflection_m: NDArray[np.float64]
    force_N: NDArray[np.float64]
    indentation_m: NDArray[np.float64]


class PlantSimulator:
    """Streaming simulated rig.  ``process`` blocks of drive volts, get photodiode volts.

    ``rng`` overrides the noise generator (default ``np.random.default_rng(config.seed)``).
    The generator is never re-seeded by :meth:`reset` or :meth:`select_surface`, so
    successive runs get independent noise, as on a real rig.
    """

    def __init__(
        self,
        config: PlantConfig | None = None,
        surface: Surface = "soft",
        rng: np.random.Generator | None = None,
    ) -> None:
        self.config = config if config is not None else PlantConfig()
        self._surface = check_surface(surface)
        cfg = self.config
        self._rng = rng if rng is not None else np.random.default_rng(cfg.seed)
        self._thr = np.ascontiguousarray(cfg.hysteresis.thresholds_V, dtype=float)
        self._w = np.ascontiguousarray(cfg.hysteresis.weights, dtype=float)
        self._Ad, self._Bd = cfg.z_dynamics.discretize_zoh(cfg.substep_s)
        a, b, A_eff = prony_step_coefficients(cfg.prony, cfg.substep_s)
        self._a = np.ascontiguousarray(a)
        self._b = np.ascontiguousarray(b)
        self._A_eff = A_eff
        self._J = np.ascontiguousarray(cfg.prony.J_per_Pa, dtype=float)
        self._C = cfg.tip.constant
        self._m = cfg.tip.exponent
        self._k = cfg.calibration.spring_constant_N_per_m
        self._Ct = cfg.calibration.sensitivity_m_per_V
        self._surface_position_m = float(cfg.surface_position_m)
        self.reset()

    # -- state --------------------------------------------------------------------------
    @property
    def surface(self) -> Surface:
        return self._surface

    @property
    def rng(self) -> np.random.Generator:
        """The noise generator (shared by every draw of this plant, never re-seeded)."""
        return self._rng

    @property
    def surface_position_m(self) -> float:
        """z_p at first contact (m): ``config.surface_position_m`` until set.

        Setting it moves the surface (a z stage raising the sample by dz lowers it by dz)
        without a reset: time, the contact history and the creep state continue.
        """
        return self._surface_position_m

    @surface_position_m.setter
    def surface_position_m(self, value: float) -> None:
        if not math.isfinite(value):
            raise ValueError(f"surface_position_m must be finite (m), got {value}")
        self._surface_position_m = float(value)

    @property
    def sample_index(self) -> int:
        """Samples processed since the last reset."""
        return self._n

    def reset(self) -> None:
        """Piezo at rest (demagnetised, 0 V), tip at the contact point, no load history."""
        self._play = np.zeros(self._thr.size)
        self._x = np.zeros((self._Ad.shape[0], 2))
        self._q = np.zeros(self._J.size)
        self._st = np.zeros(N_ST)
        self._n = 0

    def select_surface(self, surface: Surface) -> None:
        """Retract, move to ``surface`` ('soft' sample or 'hard' reference) and reset."""
        self._surface = check_surface(surface)
        self.reset()

    # -- linear z dynamics, for tests and reports -----------------------------------------
    @property
    def dc_gain_m_per_V(self) -> float:
        """DC gain of the linear z dynamics (m/V), hysteresis excluded."""
        return float(self.config.z_dynamics.dc_gain_m_per_V)

    def frequency_response(self, f_Hz: ArrayLike) -> NDArray[np.complex128]:
        """G(j 2 pi f) of the linear z dynamics (m/V), hysteresis excluded."""
        return self.config.z_dynamics.frequency_response(f_Hz)

    # -- simulation ---------------------------------------------------------------------
    @overload
    def process(self, u_V: ArrayLike, return_internals: Literal[False] = ...) -> NDArray: ...

    @overload
    def process(self, u_V: ArrayLike, return_internals: Literal[True]) -> PlantBlock: ...

    def process(self, u_V: ArrayLike, return_internals: bool = False) -> NDArray | PlantBlock:
        """Photodiode volts for each drive sample (V); with internals a :class:`PlantBlock`."""
        u = validate_waveform(u_V) if np.size(u_V) else np.zeros(0)
        n = u.size
        z = np.empty(n)
        d = np.empty(n)
        P = np.empty(n)
        h = np.empty(n)
        if n:
            plant_block(
                u, self._thr, self._w, self._play, self._Ad, self._Bd, self._x,
                int(self.config.oversampling), self._surface == "hard",
                self.config.hard_reference_compliance_m_per_N,
                self._surface_position_m, self._k, self._C, self._m, self._J,
                self._a, self._b, self._A_eff, self._q, self._st, z, d, P, h,
            )  # fmt: skip
        volts = d / self._Ct
        if self.config.noise_V_rms > 0 and n:
            volts = volts + self.config.noise_V_rms * self._rng.standard_normal(n)
        self._n += n
        if not return_internals:
            return volts
        return PlantBlock(volts, z, d, P, h)


@dataclass(frozen=True, eq=False)
class RunRecord:
    """The record part of a simulated run (all arrays aligned with ``drive_V``)."""

    surface: str
    sample_rate_Hz: float
    drive_V: NDArray[np.float64]
    photodiode_V: NDArray[np.float64]
    z_piezo_m: NDArray[np.float64]
    deflection_m: NDArray[np.float64]
    force_N: NDArray[np.float64]
    indentation_m: NDArray[np.float64]
    composed: ComposedRun


def simulate_run(
    config: PlantConfig | None,
    surface: Surface,
    waveform_V: ArrayLike,
    *,
    preroll_s: float = 1.0,
    ramp_s: float = 0.1,
    run_index: int = 0,
) -> RunRecord:
    """Ramp + cyclic pre-roll + waveform through a fresh plant; return the record part.

    Noise comes from ``SeedSequence(config.seed, spawn_key=(surface, run_index))`` so the
    soft and the hard run (and repeated runs) get independent noise, reproducibly.
    """
    cfg = config if config is not None else PlantConfig()
    check_surface(surface)
    run = compose_run(waveform_V, cfg.sample_rate_Hz, preroll_s=preroll_s, ramp_s=ramp_s)
    seq = np.random.SeedSequence(cfg.seed, spawn_key=(SURFACES.index(surface), int(run_index)))
    plant = PlantSimulator(cfg, surface, rng=np.random.default_rng(seq))
    blk = plant.process(run.samples_V, return_internals=True)
    r = run.record
    return RunRecord(
        surface=surface,
        sample_rate_Hz=cfg.sample_rate_Hz,
        drive_V=run.samples_V[r],
        photodiode_V=blk.photodiode_V[r],
        z_piezo_m=blk.z_piezo_m[r],
        deflection_m=blk.deflection_m[r],
        force_N=blk.force_N[r],
        indentation_m=blk.indentation_m[r],
        composed=run,
    )
