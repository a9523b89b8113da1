"""The cantilever calibration recorded in a bag: force curve, thermal record and result.

probe_controller publishes, during a calibrating session (``nbvs calibrate``, ``nbvs demo
--calibrate``), the force-distance ramp of the sensitivity calibration
(``/nbvs/calibration/force_curve``), the thermal-noise record of the free lever
(``/nbvs/calibration/thermal``, SignalBlocks) and the result
(``/nbvs/calibration/result``).  :func:`calibration_record` turns those decoded messages
into a :class:`~nbvs_ros.session_data.CalibrationRecord`, used by
:func:`~nbvs_ros.bag.session.load_session` and, for a calibration-only bag (no MIIC runs),
:func:`~nbvs_ros.bag.session.load_calibration`.

Bags come from anywhere: a value that is not what the recorder writes (NaN, a negative
stiffness, a broken ``details_json``, mismatched arrays, a thermal record with a gap) is
dropped with a warning, never an exception.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from ..graph import Topics
from ..session_data import CalibrationRecord, ForceCurveRecord, ThermalRecord
from ..stream import RunAssembler, StreamError

CALIBRATION_TOPICS = (Topics.CAL_FORCE_CURVE, Topics.CAL_THERMAL, Topics.CAL_RESULT)

#: (message field, SI key, check) of the CantileverCalibration numbers.  "pos": finite > 0;
#: "nonneg": finite >= 0; "pos_or_unset": finite > 0, 0 = not given (-> None).
_RESULT_FIELDS = (
    ("spring_constant_n_per_m", "spring_constant_N_per_m", "pos"),
    ("spring_constant_stderr_n_per_m", "spring_constant_N_per_m_stderr", "nonneg"),
    ("sensitivity_m_per_v", "sensitivity_m_per_V", "pos"),
    ("sensitivity_stderr_m_per_v", "sensitivity_m_per_V_stderr", "nonneg"),
    ("f0_hz", "f0_Hz", "pos"),
    ("f0_stderr_hz", "f0_Hz_stderr", "nonneg"),
    ("q", "Q", "pos"),
    ("q_stderr", "Q_stderr", "nonneg"),
    ("temperature_k", "temperature_K", "pos"),
    ("optical_lever_factor", "optical_lever_factor", "pos"),
    ("fit_reduced_chi2", "thermal_fit_reduced_chi2", "nonneg"),
    ("sensitivity_r_squared", "sensitivity_r_squared", "pos_or_unset"),
)
#: what a result cannot be without (else it is dropped as a whole)
_ESSENTIAL = ("spring_constant_N_per_m", "sensitivity_m_per_V")


def _number(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    x = float(v)
    return x if math.isfinite(x) else None


def _checked(value: Any, check: str) -> tuple[float | None, str]:
    """(value or None, why it was refused ('' if accepted or unset))."""
    x = _number(value)
    if x is None:
        return None, f"{value!r} is not a finite number"
    if check == "pos_or_unset" and x == 0:
        return None, ""
    if check in ("pos", "pos_or_unset") and not x > 0:
        return None, f"{value!r} must be > 0"
    if check == "nonneg" and x < 0:
        return None, f"{value!r} must be >= 0"
    return x, ""


def calibration_result(
    msg: Any,
    warnings: list[str],
    curve: ForceCurveRecord | None = None,
    rig: list | None = None,
    summary: dict | None = None,
) -> dict | None:
    """The SI ``calibration`` block of a CantileverCalibration message; None (and a warning)
    when its K_t or C_t is not a finite number > 0.  Other invalid numbers become None.

    ``curve``: the recorded force curve (its C_t = 1/slope names the method); ``rig``: the
    RigParameters messages in order (the sensor's values before, and after an apply);
    ``summary``: the session's 'end' event summary (whether the result was applied).
    """
    rig = rig or []
    out: dict[str, Any] = {}
    bad = []
    for name, key, check in _RESULT_FIELDS:
        value, why = _checked(getattr(msg, name, None), check)
        out[key] = value
        if why:
            bad.append(f"{name} = {why}")
    if any(out[k] is None for k in _ESSENTIAL):
        warnings.append(
            "the recorded cantilever calibration result is ignored: "
            + "; ".join(bad)
            + " (probe_controller writes no such values: an altered or foreign bag)"
        )
        return None
    if bad:
        warnings.append("recorded cantilever calibration: " + "; ".join(bad) + " (shown as NA)")
    try:
        details = json.loads(msg.details_json or "{}")
    except ValueError:
        details = None
    if not isinstance(details, dict):
        warnings.append(
            "recorded cantilever calibration: details_json is not a JSON object (ignored; "
            "the PSD figure refits the thermal record)"
        )
        details = {}
    if out["sensitivity_r_squared"] is None:  # not in the message: the session's summary
        cal = (summary or {}).get("calibration")
        r2 = _number(cal.get("sensitivity_r_squared")) if isinstance(cal, dict) else None
        out["sensitivity_r_squared"] = r2 if r2 is not None and 0 < r2 <= 1 else None
    method = str(msg.method or "")
    if curve is not None and _same(curve.slope_V_per_m * out["sensitivity_m_per_V"], 1.0):
        # the C_t the thermal tune used is the recorded force curve's (C_t = 1 / slope)
        if "force_curve" not in method:
            method = "force_curve+" + method if method else "force_curve"
        out["sensitivity_points"] = int(np.count_nonzero(curve.fitted))
        out["contact_z_m"] = curve.contact_z_m
        out["force_curve_id"] = curve.curve_id
    out["method"] = method
    out["thermal_record_id"] = str(msg.thermal_record_id or "")
    k_nom = _number(details.get("spring_constant_nominal_N_per_m"))
    nominal: dict[str, float | None] = {
        "spring_constant_N_per_m": k_nom if k_nom is not None and k_nom > 0 else None
    }
    if rig:
        c_nom = _number(getattr(rig[0], "sensitivity_m_per_v", None))
        nominal["sensitivity_m_per_V"] = c_nom if c_nom is not None and c_nom > 0 else None
        if nominal["spring_constant_N_per_m"] is None:
            k0 = _number(getattr(rig[0], "spring_constant_n_per_m", None))
            nominal["spring_constant_N_per_m"] = k0 if k0 is not None and k0 > 0 else None
    out["nominal"] = nominal
    out["thermal_fit"] = details
    out["applied"] = _applied(out, rig, summary)
    return out


def _same(a: float, b: float, rel: float = 1e-9) -> bool:
    return math.isfinite(a) and math.isfinite(b) and abs(a - b) <= rel * max(abs(a), abs(b))


def _applied(result: dict, rig: list, summary: dict | None) -> bool | None:
    """Was the result written into the deflection sensor?  The session's 'end' event says
    so; else the last recorded rig parameters hold the calibrated K_t and C_t (the session
    republishes them after applying).  None: unknown (no rig parameters)."""
    cal = (summary or {}).get("calibration")
    if isinstance(cal, dict) and isinstance(cal.get("applied"), bool):
        return bool(cal["applied"])
    if not rig:
        return None
    last = rig[-1]
    k = _number(getattr(last, "spring_constant_n_per_m", None))
    c = _number(getattr(last, "sensitivity_m_per_v", None))
    return (
        k is not None
        and c is not None
        and _same(k, result["spring_constant_N_per_m"])
        and _same(c, result["sensitivity_m_per_V"])
    )


def _array(values: Any) -> np.ndarray:
    return np.asarray(list(values), dtype=float)


def _force_curve(msgs: list, curve_id: str, warnings: list) -> ForceCurveRecord | None:
    if not msgs:
        return None
    msg = next((m for m in reversed(msgs) if curve_id and m.curve_id == curve_id), msgs[-1])
    z, v = _array(msg.z_m), _array(msg.photodiode_v)
    if z.size == 0 or z.size != v.size or not (np.all(np.isfinite(z)) and np.all(np.isfinite(v))):
        warnings.append(
            f"recorded force curve {msg.curve_id!r} ignored: z_m ({z.size}) and photodiode_v "
            f"({v.size}) are not finite arrays of the same length"
        )
        return None
    sem: np.ndarray | None = _array(msg.photodiode_sem_v)
    assert sem is not None
    if sem.size == 0:
        sem = None
    elif sem.size != z.size or not np.all(np.isfinite(sem) & (sem >= 0)):
        warnings.append(
            f"recorded force curve {msg.curve_id!r}: photodiode_sem_v ({sem.size} values) is "
            "not one finite value >= 0 per point (ignored)"
        )
        sem = None
    fitted = np.array([bool(b) for b in msg.fitted], dtype=bool)
    slope = _number(msg.slope_v_per_m)
    zc = _number(msg.contact_z_m)
    if fitted.size and fitted.size != z.size:
        warnings.append(
            f"recorded force curve {msg.curve_id!r}: fitted has {fitted.size} flags for "
            f"{z.size} points (the fit is ignored)"
        )
        fitted = np.zeros(0, dtype=bool)
    if fitted.any() and (slope is None or not slope > 0 or zc is None):
        warnings.append(
            f"recorded force curve {msg.curve_id!r}: slope_v_per_m = {msg.slope_v_per_m!r} / "
            f"contact_z_m = {msg.contact_z_m!r} is not a fit (the fit is ignored)"
        )
        fitted = np.zeros(0, dtype=bool)
    if not fitted.any():
        fitted, slope, zc = np.zeros(z.size, dtype=bool), float("nan"), float("nan")
    rate = _number(msg.sample_rate_hz)
    return ForceCurveRecord(
        curve_id=str(msg.curve_id),
        surface=str(msg.surface),
        z_m=z,
        photodiode_V=v,
        photodiode_sem_V=sem,
        fitted=fitted,
        contact_z_m=float(zc) if zc is not None else float("nan"),
        slope_V_per_m=float(slope) if slope is not None else float("nan"),
        samples_per_point=int(msg.samples_per_point),
        sample_rate_Hz=rate if rate is not None and rate > 0 else 0.0,
    )


def _thermal(msgs: list, run_id: str, warnings: list) -> ThermalRecord | None:
    if not msgs:
        return None
    ids = list(dict.fromkeys(m.run_id for m in msgs))
    rid = run_id if run_id in ids else ids[-1]
    asm = RunAssembler(rid)
    try:
        for m in msgs:
            if m.run_id == rid:
                asm.add(m)
        v = asm.record()
    except StreamError as exc:
        warnings.append(f"recorded thermal record ignored: {exc}")
        return None
    rate = _number(asm.sample_rate_hz)
    if rate is None or not rate > 0 or not np.all(np.isfinite(v)):
        warnings.append(
            f"recorded thermal record {rid!r} ignored: sample rate {asm.sample_rate_hz!r} Hz "
            "or non-finite samples"
        )
        return None
    return ThermalRecord(rid, rate, np.asarray(v, dtype=float))


def calibration_record(
    other: dict[str, list],
    warnings: list[str],
    summary: dict | None = None,
    rig: list | None = None,
) -> CalibrationRecord | None:
    """The calibration in a bag's decoded messages (topic -> messages in order); None if the
    bag has none.  ``summary``: the 'end' event's summary (says whether it was applied);
    ``rig``: the RigParameters messages in order (the sensor's values before and after)."""
    results = other.get(Topics.CAL_RESULT, [])
    curves = other.get(Topics.CAL_FORCE_CURVE, [])
    blocks = other.get(Topics.CAL_THERMAL, [])
    if not (results or curves or blocks):
        return None
    msg = results[-1] if results else None
    curve = _force_curve(curves, str(getattr(msg, "curve_id", "") or ""), warnings)
    result = calibration_result(msg, warnings, curve, rig, summary) if msg is not None else None
    thermal = _thermal(blocks, str(getattr(msg, "thermal_record_id", "") or ""), warnings)
    if result is None and curve is None and thermal is None:
        return None
    return CalibrationRecord(result, curve, thermal)
