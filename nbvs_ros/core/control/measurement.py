"""The NBVS measurement sequence, independent of how a run is played.

``learn_input`` runs the static hold and the MIIC iterations (paper Sec. II-C, Eq. 1) against
any ``play`` function that plays a drive waveform (V) on a surface and returns the measured
force record (N): the simulated plant here, the z-piezo driver action in the ROS graph.
``simulate_measurement`` is the whole session on the simulated plant in one process, the
reference the node graph is tested against.

Every measured run is checked for loss of contact before MIIC scores it: a force sample
<= 0 means the tip left the surface (the force clamps at 0 plus sensor noise), which breaks
the Lee-Radok contact model of the analysis and the premise of the learner; learning then
fails with :class:`LossOfContactError` ("raise the preload or lower the rms") instead of
running on until the errors grow and the divergence guard blames the static gain.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from ...errors import NbvsError
from .hold import HoldPlan, HoldResult, evaluate_hold, hold_plan
from .miic import IterationReport, MIICConfig, MIICLearner
from .tracking import tracking_errors
from .trajectory import MIN_PRELOAD_TO_RMS, band_limited_white_noise

#: play(drive_V, surface, label) -> measured force record (N), same length as drive_V.
PlayFn = Callable[[NDArray[np.float64], str, str], NDArray[np.float64]]


class MeasurementCancelled(NbvsError, RuntimeError):
    """The caller asked the sequence to stop (e.g. an action goal was cancelled)."""


class LossOfContactError(NbvsError, ValueError):
    """A learning run's measured force touched 0: the tip lost contact with the sample.

    A ValueError like the other "bad settings" errors (the preload is too small for the rms),
    so callers that report ValueErrors as one line (the miic_learner node) report it too.

    Attributes
    ----------
    iteration : int
        Table I number (1-based) of the run that lost contact.
    n_samples : int
        Samples of its measured force record that are <= 0.
    min_force_N : float
        The smallest measured force of that record (N).
    history : list of IterationReport
        Reports of the iterations before it.
    """

    def __init__(
        self,
        message: str,
        iteration: int,
        n_samples: int,
        min_force_N: float,
        history: list[IterationReport],
    ) -> None:
        super().__init__(message)
        self.iteration = iteration
        self.n_samples = n_samples
        self.min_force_N = min_force_N
        self.history = list(history)


def check_contact(
    force_N: NDArray[np.float64],
    desired_force_N: NDArray[np.float64],
    iteration: int,
    history: list[IterationReport] | None = None,
) -> None:
    """Raise :class:`LossOfContactError` if the measured ``force_N`` has samples <= 0.

    Parameters
    ----------
    force_N : ndarray of float64
        Measured force record of one learning run (N).
    desired_force_N : ndarray of float64
        The desired force z_d (N); its mean (preload) and standard deviation (rms) go into
        the message, with the rule preload >= 5x rms.
    iteration : int
        Table I number of the run (1-based).
    history : list of IterationReport, optional
        Reports of the earlier iterations: when the tracking error of this run grew from the
        last one although the preload satisfies the rule, the message says that a diverging
        learner may be the cause.

    Notes
    -----
    Off the surface the measured force is 0 plus sensor noise, so about half of the samples
    taken while the tip is off read <= 0: the count is a lower bound of the time off (about
    half of it), and a record in contact (force >> noise) never has such samples.
    """
    f = np.asarray(force_N, dtype=np.float64)
    lost = f <= 0.0
    n_lost = int(np.count_nonzero(lost))
    if n_lost == 0:
        return
    zd = np.asarray(desired_force_N, dtype=np.float64)
    preload, rms = float(zd.mean()), float(zd.std())
    ratio = f"{preload / rms:.2f}x" if rms > 0 else "inf x"
    f_min = float(f.min())
    message = (
        f"loss of contact in iteration {iteration}: {n_lost} samples with force <= 0 "
        f"(min F = {f_min:.3g} N); raise the preload or lower the rms "
        f"(preload >= {MIN_PRELOAD_TO_RMS:g}x rms; now preload {preload:.3g} N = {ratio} "
        f"rms {rms:.3g} N)"
    )
    if history and rms > 0 and preload >= MIN_PRELOAD_TO_RMS * rms and f.shape == zd.shape:
        before = history[-1].e2_ac_percent
        now = tracking_errors(f, zd).e2_ac_percent
        if now > before:
            message += (
                f"; the AC-part E2 also grew ({before:.3g} -> {now:.3g} %): with the preload "
                f"already >= {MIN_PRELOAD_TO_RMS:g}x rms suspect divergence (check the static "
                "gain sign and the contact point)"
            )
    raise LossOfContactError(message, iteration, n_lost, f_min, history or [])


@dataclass
class LearnResult:
    """Outcome of MIIC learning: the input to replay and what each iteration measured."""

    learned_input_V: NDArray[np.float64]
    history: list[IterationReport]
    hold: HoldResult
    run_labels: list[str] = field(default_factory=list)
    stop_reason: str = ""
    best_index: int = 0  # index into history/run_labels of the run that played the input

    @property
    def best_label(self) -> str:
        return self.run_labels[self.best_index]


def learn_input(
    play: PlayFn,
    desired_force_N: NDArray[np.float64],
    config: MIICConfig,
    *,
    surface: str = "soft",
    plan: HoldPlan | None = None,
    on_report: Callable[[IterationReport], None] | None = None,
    cancelled: Callable[[], bool] | None = None,
    initial_input_V: NDArray[np.float64] | None = None,
) -> LearnResult:
    """Hold, then iterate MIIC until the learner stops; return the best input and its force.

    ``initial_input_V`` (V, the length of ``desired_force_N``): a warm start, e.g. the input
    learned at a neighbouring map point; iteration 1 plays it instead of u_0 = z_d / g + u_c
    (Eq. 1, k = 0).  The static hold still runs first: it proves contact before a full-range
    input is played and gives the static gain the DC secant step starts from.

    Iteration k (1-based, as in Table I) is the k-th played input; the report of iteration k
    scores its measured force.  The input returned is the one with the lowest AC-part E2
    among the played ones (the same order as the whole-signal E2: the numerators are the
    same; a NaN E2 never wins); ``best_index`` names its run, whose soft record is the one to
    pair with the hard replay of that same input.

    Raises
    ------
    ValueError
        From the hold (:func:`~nbvs_ros.core.control.hold.evaluate_hold`, a
        :class:`~nbvs_ros.core.control.hold.HoldError`): not in contact, or a sample softer than
        the hold range allows.
    LossOfContactError
        A run's measured force has samples <= 0 (checked before MIIC scores the run).
    MIICDivergedError
        The AC-part E2 (``config.convergence_metric``) grew two iterations in a row.
    """
    zd = np.asarray(desired_force_N, dtype=float)
    plan = plan or hold_plan(sample_rate_Hz=config.sample_rate_Hz)
    hold = evaluate_hold(plan, play(plan.waveform_V, surface, "hold"), float(zd.mean()))
    learner = MIICLearner(
        zd, config, static_gain=hold.static_gain_N_per_V, contact_offset_V=hold.contact_offset_V
    )
    if initial_input_V is None:
        u = learner.initial_input()
    else:
        u = np.array(initial_input_V, dtype=np.float64).ravel()
        if u.shape != zd.shape or not np.isfinite(u).all():
            raise ValueError(
                f"initial input has {u.size} samples (finite: {bool(np.isfinite(u).all())}) "
                f"but the trajectory has {zd.size}; give a finite input of the trajectory's "
                "length (or none for a cold start)"
            )
    played: list[tuple[float, NDArray[np.float64], NDArray[np.float64]]] = []
    labels: list[str] = []
    history: list[IterationReport] = []
    stop_reason = ""
    for k in range(1, config.max_iterations + 1):
        if cancelled is not None and cancelled():
            raise MeasurementCancelled(f"cancelled before iteration {k}")
        label = f"it{k:02d}"
        z = play(u, surface, label)
        check_contact(z, zd, k, history)
        u_next, report = learner.update(u, z)
        report = _renumber(report, k)
        history.append(report)
        labels.append(label)
        played.append((report.e2_ac_percent, u, z))
        if on_report is not None:
            on_report(report)
        if report.stop:
            stop_reason = report.stop_reason
            break
        u = u_next
    else:
        stop_reason = "max_iterations"
    best = min(
        range(len(played)), key=lambda i: played[i][0] if np.isfinite(played[i][0]) else np.inf
    )
    return LearnResult(played[best][1], history, hold, labels, stop_reason, best)


def _renumber(report: IterationReport, k: int) -> IterationReport:
    """Table I numbering: iteration k is the k-th played input (the learner counts from 0)."""
    return replace(report, iteration=k)


@dataclass
class SimulatedMeasurement:
    """A whole session on the simulated plant: trajectory, learning, hard replay, analysis."""

    desired_force_N: NDArray[np.float64]
    learn: LearnResult
    soft_photodiode_V: NDArray[np.float64]
    hard_photodiode_V: NDArray[np.float64]
    analysis: object  # nbvs_ros.core.identification.analysis.AnalysisResult
    config: object = None  # the PlantConfig used
    #: iteration (1-based) -> (drive record V, photodiode record V) of every MIIC run
    runs: dict = field(default_factory=dict)


def simulate_measurement(
    plant=None,
    trajectory=None,
    miic: MIICConfig | None = None,
    *,
    order: int | None = 4,
    method: str = "joint",
    preroll_s: float = 1.0,
    on_report: Callable[[IterationReport], None] | None = None,
) -> SimulatedMeasurement:
    """Run the paper's session on a simulated rig in this process (no ROS).

    ``plant``: a :class:`~nbvs_ros.core.physics.plant.PlantConfig` (default: the paper's rig with
    seed 0);
    ``trajectory``: the desired force (N), default ideal band-limited white noise (4.5 kHz,
    6 s, 50 kHz).  Returns the learned input's soft record, the hard replay and the analysis of
    the pair (Eq. 6-12).
    """
    # scipy (~1.5 s); only the in-process simulation analyses
    from ..identification.analysis import CalibrationInputs, FitOptions, analyze_deflections  # noqa: PLC0415

    # numba plant kernel (~1.5 s); the MIIC learner node does not need it
    from ..physics.plant import PlantConfig, check_surface, simulate_run  # noqa: PLC0415

    cfg = plant if plant is not None else PlantConfig(seed=0)
    zd = band_limited_white_noise() if trajectory is None else np.asarray(trajectory, float)
    miic = miic or MIICConfig(
        sample_rate_Hz=cfg.sample_rate_Hz, max_iterations=6, target_e2_percent=0.0
    )
    cal = cfg.calibration
    kc = cal.spring_constant_N_per_m * cal.sensitivity_m_per_V
    photodiode: dict[str, NDArray[np.float64]] = {}
    runs: dict[int, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}

    def play(u: NDArray[np.float64], surface: str, label: str) -> NDArray[np.float64]:
        run_index = 0 if label == "hold" else int(label[2:]) if label.startswith("it") else 99
        pre = 0.0 if label == "hold" else preroll_s
        rec = simulate_run(cfg, check_surface(surface), u, preroll_s=pre, run_index=run_index)
        photodiode[label] = rec.photodiode_V
        if label.startswith("it"):
            runs[int(label[2:])] = (rec.drive_V, rec.photodiode_V)
        return kc * rec.photodiode_V

    learned = learn_input(play, zd, miic, on_report=on_report)
    best_label = learned.best_label
    hard = simulate_run(
        cfg, "hard", learned.learned_input_V, preroll_s=preroll_s, run_index=1000
    ).photodiode_V
    soft = photodiode[best_label]
    result = analyze_deflections(
        soft,
        hard,
        cfg.sample_rate_Hz,
        CalibrationInputs(cal),
        cfg.tip,
        fit=FitOptions(order=order, method=method),
    )
    return SimulatedMeasurement(zd, learned, soft, hard, result, cfg, runs)
