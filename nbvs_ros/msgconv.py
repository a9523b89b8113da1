"""nbvs_msgs messages <-> numpy arrays and core objects.

The only place that knows both the message fields (lower-case ROS names, see
:func:`nbvs_ros.graph.ros_name`) and the core objects (SI-suffixed Python names).  Imports the
generated message classes, never rclpy.
"""

from __future__ import annotations

import array
import json
from typing import Any

import numpy as np
from nbvs_msgs.msg import (
    ComplianceSpectrum,
    IterationReport,
    PronySeries,
    SignalBlock,
    TrajectorySpec,
    Waveform,
)
from numpy.typing import NDArray

from .core.control.miic import IterationReport as CoreReport
from .core.control.trajectory import (
    Trajectory,
    TrajectorySettings,
    canonical_kind,
    resolve_settings,
)
from .core.identification.compliance import ComplianceSpectrum as CoreSpectrum
from .core.model.prony import PronySeries as CorePronySeries


def to_float_array(x: NDArray[np.float64]) -> array.array:
    """float64 samples as the array.array rclpy assigns without a per-element copy loop."""
    return array.array("d", np.ascontiguousarray(x, dtype=np.float64).tobytes())


# ------------------------------------------------------------------------------- blocks


def make_block(
    run_id: str,
    signal: str,
    unit: str,
    data: NDArray[np.float64],
    *,
    first_sample_index: int,
    sample_rate_hz: float,
    block_index: int,
    last: bool,
    record_start_index: int = 0,
    record_length: int = 0,
    surface: str = "",
    stamp: Any = None,
) -> SignalBlock:
    """A filled ``nbvs_msgs/SignalBlock``."""
    msg = SignalBlock()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.run_id = run_id
    msg.signal = signal
    msg.unit = unit
    msg.surface = surface
    msg.first_sample_index = int(first_sample_index)
    msg.record_start_index = int(record_start_index)
    msg.record_length = int(record_length)
    msg.sample_rate_hz = float(sample_rate_hz)
    msg.block_index = int(block_index)
    msg.last = bool(last)
    msg.data = to_float_array(data)
    return msg


def derived_block(
    msg: SignalBlock,
    signal: str,
    unit: str,
    data: NDArray[np.float64],
    *,
    surface: str | None = None,
    stamp: Any = None,
) -> SignalBlock:
    """A block of another signal with the same run, indices and window as ``msg`` (and its
    surface and stamp unless given: the rig answers with its own surface and time)."""
    return make_block(
        msg.run_id,
        signal,
        unit,
        data,
        first_sample_index=msg.first_sample_index,
        sample_rate_hz=msg.sample_rate_hz,
        block_index=msg.block_index,
        last=msg.last,
        record_start_index=msg.record_start_index,
        record_length=msg.record_length,
        surface=msg.surface if surface is None else surface,
        stamp=msg.header.stamp if stamp is None else stamp,
    )


# ------------------------------------------------------------------------------- waveforms


def waveform_samples(msg: Waveform) -> NDArray[np.float64]:
    """The samples of a Waveform as a writable float64 copy."""
    return np.frombuffer(msg.samples, dtype=np.float64).copy()


def input_waveform(
    waveform_id: str,
    u_V: NDArray[np.float64],
    sample_rate_Hz: float,
    cutoff_Hz: float,
    parameters: dict[str, Any] | None = None,
) -> Waveform:
    """A piezo input (V) as a Waveform of kind ``miic_input``."""
    msg = Waveform(
        waveform_id=waveform_id,
        kind="miic_input",
        unit="V",
        sample_rate_hz=float(sample_rate_Hz),
        cutoff_hz=float(cutoff_Hz),
        parameters_json=json.dumps(parameters) if parameters else "",
    )
    msg.samples = to_float_array(u_V)
    return msg


def trajectory_message(traj_id: str, traj: Trajectory) -> Waveform:
    """A desired force trajectory (N) as a Waveform."""
    msg = Waveform()
    msg.waveform_id = traj_id
    msg.kind = traj.kind
    msg.unit = "N"
    msg.sample_rate_hz = traj.sample_rate_Hz
    msg.cutoff_hz = traj.cutoff_Hz
    msg.parameters_json = json.dumps(traj.parameters, sort_keys=True)
    msg.samples = to_float_array(traj.samples)
    return msg


def spec_settings(spec: Any, defaults: TrajectorySettings) -> TrajectorySettings:
    """The settings a TrajectorySpec asks for, with ``defaults`` (the trajectory_server's
    parameters) for every field left unset: 0 (numbers) or '' (kind) mean "the server's
    default".  ``seed`` is always the spec's (0 is a seed).  ``f_start_hz`` is the multisine /
    chirp lower frequency; non-zero with white noise is refused.  Raises ValueError (one line)
    for invalid settings (:func:`~nbvs_ros.core.control.trajectory.resolve_settings`).

    Note: a default-constructed ``TrajectorySpec()`` is *not* unset: the message's own
    defaults are the paper's values (4.5 kHz, 6 s, ...).  Build requests with
    :func:`trajectory_spec` to leave fields to the server.
    """
    return resolve_settings(
        defaults,
        kind=spec.kind or None,
        cutoff_Hz=spec.cutoff_hz or None,
        duration_s=spec.duration_s or None,
        sample_rate_Hz=spec.sample_rate_hz or None,
        rms_N=spec.rms_n or None,
        preload_N=spec.preload_n or None,
        f_min_Hz=spec.f_start_hz or None,
        seed=int(spec.seed),
    )


def trajectory_spec(
    *,
    kind: str | None = None,
    rms_N: float | None = None,
    preload_N: float | None = None,
    duration_s: float | None = None,
    cutoff_Hz: float | None = None,
    sample_rate_Hz: float | None = None,
    f_min_Hz: float | None = None,
    seed: int = 0,
) -> TrajectorySpec:
    """A TrajectorySpec request: the given settings, every other field 0 / '' (= the
    trajectory_server's parameter, see :func:`spec_settings`)."""
    spec = TrajectorySpec()
    spec.kind = canonical_kind(kind) if kind else ""
    spec.rms_n = float(rms_N or 0.0)
    spec.preload_n = float(preload_N or 0.0)
    spec.duration_s = float(duration_s or 0.0)
    spec.cutoff_hz = float(cutoff_Hz or 0.0)
    spec.sample_rate_hz = float(sample_rate_Hz or 0.0)
    spec.f_start_hz = float(f_min_Hz or 0.0)
    spec.seed = int(seed)
    return spec


def trajectory_record(waveform: Any) -> dict[str, Any]:
    """The trajectory a Waveform from the trajectory_server was made with, SI names:
    ``id``, ``kind``, ``rms_N``, ``preload_N``, ``duration_s``, ``cutoff_Hz``,
    ``sample_rate_Hz``, ``f_min_Hz`` (None for white noise), ``seed`` (None unless white
    noise), ``allow_low_preload``, ``n_samples``.  Values come from the resolved generator
    parameters in ``parameters_json`` (what was generated, not what was asked)."""
    try:
        p = json.loads(waveform.parameters_json or "{}")
    except ValueError:
        p = {}
    if not isinstance(p, dict):
        p = {}
    kind = canonical_kind(str(waveform.kind))
    f_min = p.get("f_min_Hz", p.get("f0_Hz"))
    return {
        "id": str(waveform.waveform_id),
        "kind": kind,
        "rms_N": p.get("rms_N"),
        "preload_N": p.get("preload_N"),
        "duration_s": p.get("duration_s"),
        "cutoff_Hz": float(waveform.cutoff_hz),
        "sample_rate_Hz": float(waveform.sample_rate_hz),
        "f_min_Hz": None if kind == "white_noise" else f_min,
        "seed": p.get("seed") if kind == "white_noise" else None,
        "allow_low_preload": bool(p.get("allow_low_preload", False)),
        "n_samples": len(waveform.samples),
    }


# ------------------------------------------------------------------------------- MIIC


def report_message(r: CoreReport, run_id: str, max_abs_u_V: float) -> IterationReport:
    """One MIIC iteration (Table I row) as an IterationReport."""
    return IterationReport(
        iteration=r.iteration,
        run_id=run_id,
        e2_percent=r.e2_percent,
        einf_percent=r.einf_percent,
        e2_ac_percent=r.e2_ac_percent,
        einf_ac_percent=r.einf_ac_percent,
        guarded_noise_bins=r.held_bins,
        guarded_clipped_bins=r.clipped_high_bins + r.clipped_low_bins,
        max_abs_input_v=max_abs_u_V,
        converged=r.converged,
    )


# ------------------------------------------------------------------------------- results


def prony_message(
    series: CorePronySeries, method: str, session_id: str, rms_residual_per_Pa: float
) -> PronySeries:
    """A fitted Prony series (Eq. 10-12) with its standard errors as a PronySeries."""
    msg = PronySeries(
        session_id=session_id,
        method=method,
        order=series.order,
        j0_per_pa=series.J0_per_Pa,
        j_per_pa=list(series.J_per_Pa),
        tau_s=list(series.tau_s),
        instantaneous_modulus_pa=series.instantaneous_modulus_Pa,
        relaxed_modulus_pa=series.relaxed_modulus_Pa,
        residual_rms_per_pa=rms_residual_per_Pa,
    )
    msg.j0_stderr_per_pa = float(series.J0_stderr or 0.0)
    msg.j_stderr_per_pa = [float(x) for x in (series.J_stderr or ())]
    msg.tau_stderr_s = [float(x) for x in (series.tau_stderr or ())]
    return msg


#: PronySeries fields of the uncertainty budget (proposed; set only when the generated
#: message has them): name -> attribute of AnalysisResult / its budget.
PRONY_UNCERTAINTY_FIELDS = (
    ("instantaneous_modulus_stderr_pa", "instantaneous_modulus_stderr_Pa"),
    ("relaxed_modulus_stderr_pa", "relaxed_modulus_stderr_Pa"),
    ("instantaneous_modulus_calibration_stderr_pa", "instantaneous_modulus_calibration_stderr_Pa"),
    ("relaxed_modulus_calibration_stderr_pa", "relaxed_modulus_calibration_stderr_Pa"),
    ("instantaneous_modulus_total_stderr_pa", "instantaneous_modulus_total_stderr_Pa"),
    ("relaxed_modulus_total_stderr_pa", "relaxed_modulus_total_stderr_Pa"),
    ("calibration_relative_stderr", "relative_calibration_stderr"),
    ("j0_dc_per_pa", "J0_dc_per_Pa"),
    ("j0_dc_stderr_per_pa", "J0_dc_stderr_per_Pa"),
)


def set_prony_uncertainty(msg: PronySeries, result: Any) -> list[str]:
    """Copy the uncertainty budget of an AnalysisResult into ``msg``'s budget fields.

    Only the fields the generated message has are set (NaN for an unknown value), so this
    works before and after the fields are added to PronySeries.msg; returns the names set.
    """
    have = set(msg.get_fields_and_field_types())
    budget = getattr(result, "budget", None)
    done = []
    for name, attr in PRONY_UNCERTAINTY_FIELDS:
        if name not in have:
            continue
        v = getattr(result, attr, None)
        if v is None and budget is not None:
            v = getattr(budget, attr, None)
        setattr(msg, name, float("nan") if v is None else float(v))
        done.append(name)
    if "unknown_calibration_sources" in have and budget is not None:
        msg.unknown_calibration_sources = list(budget.unknown)
        done.append("unknown_calibration_sources")
    return done


def set_prony_result(msg: PronySeries, result: Any) -> None:
    """Everything of an AnalysisResult a PronySeries carries besides the series: the
    uncertainty budget, J0 from the DC identity, the indenter and the validity warnings."""
    set_prony_uncertainty(msg, result)
    budget = getattr(result, "budget", None)
    if budget is not None:
        msg.calibration_relative_stderr = float(budget.relative_calibration_stderr)
    for name, attr in (
        ("j0_dc_per_pa", "J0_dc_per_Pa"),
        ("j0_dc_stderr_per_pa", "J0_dc_stderr_per_Pa"),
    ):
        v = getattr(result, attr, None)
        setattr(msg, name, float("nan") if v is None else float(v))
    indenter = getattr(result, "indenter", None)
    msg.indenter = str(getattr(indenter, "kind", indenter) or "paraboloid")
    warnings = tuple(getattr(result, "warnings", ()))
    msg.warning_codes = [str(getattr(w, "code", "")) for w in warnings]
    msg.warning_messages = [str(getattr(w, "message", w)) for w in warnings]


def warnings_of(msg: PronySeries) -> list[dict[str, str]]:
    """The validity warnings a PronySeries carries, as JSON objects {code, message}."""
    return [
        {"code": c, "message": m}
        for c, m in zip(msg.warning_codes, msg.warning_messages, strict=False)
    ]


def prony_dict(msg: PronySeries) -> dict[str, Any]:
    """A PronySeries message as the JSON block of session results."""
    return {
        "J0": msg.j0_per_pa,
        "J": list(msg.j_per_pa),
        "tau": list(msg.tau_s),
        "J0_stderr": msg.j0_stderr_per_pa,
        "J_stderr": list(msg.j_stderr_per_pa),
        "tau_stderr": list(msg.tau_stderr_s),
    }


def prony_series(msg: PronySeries) -> CorePronySeries:
    """The core Prony series of a PronySeries message (stderrs kept; empty ones as None)."""
    n = int(msg.order)
    j_sd = [float(x) for x in msg.j_stderr_per_pa]
    t_sd = [float(x) for x in msg.tau_stderr_s]
    return CorePronySeries(
        J0_per_Pa=float(msg.j0_per_pa),
        J_per_Pa=tuple(float(x) for x in msg.j_per_pa),
        tau_s=tuple(float(x) for x in msg.tau_s),
        J0_stderr=float(msg.j0_stderr_per_pa),
        J_stderr=tuple(j_sd) if len(j_sd) == n else None,
        tau_stderr=tuple(t_sd) if len(t_sd) == n else None,
    )


def spectrum_message(spec: CoreSpectrum, session_id: str) -> ComplianceSpectrum:
    """The binned complex compliance (Eq. 8-9) as a ComplianceSpectrum."""
    msg = ComplianceSpectrum(session_id=session_id)
    msg.frequency_hz = to_float_array(spec.freq_Hz)
    msg.real_per_pa = to_float_array(spec.value.real)
    msg.imag_per_pa = to_float_array(spec.value.imag)
    msg.stderr_per_pa = to_float_array(spec.stderr)
    msg.weight = to_float_array(spec.weight)
    msg.spike = [bool(s) for s in spec.spike]
    msg.bins_per_point = [int(n) for n in spec.n_bins]
    return msg
