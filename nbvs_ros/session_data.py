"""Everything one NBVS session produced, as plain arrays: the input of reports and re-analysis.

Built from a recorded bag (:mod:`nbvs_ros.bag`) or from an in-process simulated measurement
(:func:`from_simulated`).  ROS-free.  All arrays are the *record* part of a run (after ramp and
pre-roll), sampled at ``sample_rate_Hz``; SI units.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .core.identification.compliance import indentation_m as _indentation_m
from .core.model.indenter import Indenter
from .core.model.rig import Calibration, Sampling, Tip, as_indenter

if TYPE_CHECKING:  # pragma: no cover
    from .core.identification.analysis import AnalysisResult

_SAMPLING = Sampling()


@dataclass
class RunData:
    """One played waveform and what was measured (record part)."""

    run_id: str
    surface: str  # "soft" or "hard"
    sample_rate_Hz: float
    drive_V: NDArray[np.float64]  # piezo input u(t)
    deflection_m: NDArray[np.float64]  # cantilever deflection d(t) = C_t V
    force_N: NDArray[np.float64]  # F = K_t C_t V (Eq. 6)

    @property
    def time_s(self) -> NDArray[np.float64]:
        return np.arange(self.drive_V.size) / self.sample_rate_Hz


@dataclass
class IterationData:
    """One MIIC iteration (Table I numbering: 1 = the run of u_0)."""

    iteration: int
    e2_percent: float
    einf_percent: float
    e2_ac_percent: float
    einf_ac_percent: float
    run: RunData | None = None


@dataclass
class ForceCurveRecord:
    """A recorded force-distance ramp (``/nbvs/calibration/force_curve``) and its line fit.

    On the fitted points V = V_free + slope (z - contact_z)
    (:mod:`nbvs_ros.core.calibration.sensitivity`);
    C_t = 1 / slope.
    """

    curve_id: str
    surface: str
    z_m: NDArray[np.float64]
    photodiode_V: NDArray[np.float64]
    photodiode_sem_V: NDArray[np.float64] | None  # None when not recorded (or unusable)
    fitted: NDArray[np.bool_]  # all False when the fit failed
    contact_z_m: float
    slope_V_per_m: float  # 0 (or NaN) when the fit failed
    samples_per_point: int = 0
    sample_rate_Hz: float = 0.0


@dataclass
class ThermalRecord:
    """The free lever's thermal-noise photodiode record (``/nbvs/calibration/thermal``)."""

    run_id: str
    sample_rate_Hz: float
    photodiode_V: NDArray[np.float64]


@dataclass
class CalibrationRecord:
    """The cantilever calibration recorded in a bag: force curve, thermal record, result.

    ``result`` has the SI keys of the session JSON's ``calibration`` block
    (``spring_constant_N_per_m``, ``spring_constant_N_per_m_stderr``, ``sensitivity_m_per_V``,
    ``sensitivity_m_per_V_stderr``, ``f0_Hz``, ``f0_Hz_stderr``, ``Q``, ``Q_stderr``,
    ``temperature_K``, ``optical_lever_factor``, ``thermal_fit_reduced_chi2``, ``method``,
    ``nominal``, ``thermal_fit``, ``applied``, ...); a value the bag does not give validly is
    None.  ``result`` is None when the bag has no usable result message (e.g. the thermal
    fit failed after the force curve).
    """

    result: dict | None = None
    force_curve: ForceCurveRecord | None = None
    thermal: ThermalRecord | None = None

    @property
    def details(self) -> dict:
        """The thermal fit's details (band_Hz, floor_V2_per_Hz, ...) or {}."""
        d = (self.result or {}).get("thermal_fit")
        return d if isinstance(d, dict) else {}


@dataclass
class SessionData:
    session_id: str
    sample_rate_Hz: float
    cutoff_Hz: float
    desired_force_N: NDArray[np.float64]
    iterations: list[IterationData]
    soft_run: RunData  # the learned input on the soft sample
    hard_run: RunData  # the same input replayed on the hard reference
    calibration: Calibration
    tip: Indenter  # the indenter the analysis assumes (Tip: the paper's spherical tip)
    analysis: AnalysisResult | None = None
    rig_parameters: dict = field(default_factory=dict)
    software_versions: dict = field(default_factory=dict)
    bag_path: str = ""
    #: False for a bare force/indentation record (a CSV): no drive, no MIIC iterations, so
    #: the tracking and z-axis figures are left out of its report.
    has_runs: bool = True
    #: the cantilever calibration recorded with the session (``--calibrate``), else None
    calibration_record: CalibrationRecord | None = None

    @property
    def indentation_m(self) -> NDArray[np.float64]:
        """Z_I = d_H - d_S (Eq. 7, deflections already in metres)."""
        return _indentation_m(self.soft_run.deflection_m, self.hard_run.deflection_m)


def from_simulated(m, session_id: str = "simulated") -> SessionData:
    """SessionData of a :class:`nbvs_ros.core.control.measurement.SimulatedMeasurement`."""
    # numba plant kernel and scipy; bag and report do not need them
    from .core.physics.plant import PlantConfig  # noqa: PLC0415

    cfg = m.config if hasattr(m, "config") else PlantConfig()
    cal, tip, fs = cfg.calibration, cfg.tip, cfg.sample_rate_Hz
    ct, kt = cal.sensitivity_m_per_V, cal.spring_constant_N_per_m

    def run(run_id: str, surface: str, u, v) -> RunData:
        return RunData(
            run_id, surface, fs, np.asarray(u), ct * np.asarray(v), kt * ct * np.asarray(v)
        )

    iters = []
    for rep in m.learn.history:
        rd = None
        if rep.iteration in m.runs:
            u, v = m.runs[rep.iteration]
            rd = run(f"{session_id}-it{rep.iteration:02d}-soft", "soft", u, v)
        iters.append(
            IterationData(
                rep.iteration,
                rep.e2_percent,
                rep.einf_percent,
                rep.e2_ac_percent,
                rep.einf_ac_percent,
                rd,
            )
        )
    u = m.learn.learned_input_V
    return SessionData(
        session_id=session_id,
        sample_rate_Hz=fs,
        cutoff_Hz=_SAMPLING.cutoff_Hz,
        desired_force_N=np.asarray(m.desired_force_N),
        iterations=iters,
        soft_run=run(f"{session_id}-soft", "soft", u, m.soft_photodiode_V),
        hard_run=run(f"{session_id}-hard", "hard", u, m.hard_photodiode_V),
        calibration=cal,
        tip=tip,
        analysis=m.analysis,
    )


def from_record(
    name: str,
    force_N,
    indentation_m,
    sample_rate_Hz: float,
    tip: Indenter | Tip,
    calibration: Calibration | None = None,
    cutoff_Hz: float = _SAMPLING.cutoff_Hz,
    defl_soft_m=None,
    defl_hard_m=None,
) -> SessionData:
    """SessionData of a bare record (CSV input): force and indentation, optionally deflections.

    Without deflections the soft deflection is taken as 0 and the hard one as the
    indentation, so ``indentation_m`` (Eq. 7) is exact; the deflection figure is then omitted.
    """
    f = np.asarray(force_N, dtype=float)
    h = np.asarray(indentation_m, dtype=float)
    ds = np.zeros_like(f) if defl_soft_m is None else np.asarray(defl_soft_m, dtype=float)
    dh = h.copy() if defl_hard_m is None else np.asarray(defl_hard_m, dtype=float)
    empty = np.zeros(0)
    return SessionData(
        session_id=name,
        sample_rate_Hz=sample_rate_Hz,
        cutoff_Hz=cutoff_Hz,
        desired_force_N=f,
        iterations=[],
        soft_run=RunData(f"{name}-soft", "soft", sample_rate_Hz, empty, ds, f),
        hard_run=RunData(f"{name}-hard", "hard", sample_rate_Hz, empty, dh, empty),
        calibration=calibration or Calibration(),
        tip=as_indenter(tip),
        has_runs=False,
    )
