"""The session result (JSON-ready summary) and its text tables (Table I and II)."""

from __future__ import annotations

import re

import numpy as np

from ..core.model.prony import creep_time_grid
from ..core.model.rheology import rheology_blocks, rheology_frequencies_Hz
from ..msgconv import prony_dict, prony_series, warnings_of
from .options import SessionOptions

#: Summary keys of the uncertainty budget and the PronySeries fields they come from (the
#: fields are proposed: read with getattr so the summary works before and after they exist).
UNCERTAINTY_KEYS = (
    ("instantaneous_modulus_stderr_Pa", "instantaneous_modulus_stderr_pa"),
    ("relaxed_modulus_stderr_Pa", "relaxed_modulus_stderr_pa"),
    ("instantaneous_modulus_calibration_stderr_Pa", "instantaneous_modulus_calibration_stderr_pa"),
    ("relaxed_modulus_calibration_stderr_Pa", "relaxed_modulus_calibration_stderr_pa"),
    ("instantaneous_modulus_total_stderr_Pa", "instantaneous_modulus_total_stderr_pa"),
    ("relaxed_modulus_total_stderr_Pa", "relaxed_modulus_total_stderr_pa"),
    ("calibration_relative_stderr", "calibration_relative_stderr"),
    ("J0_dc_per_Pa", "j0_dc_per_pa"),
    ("J0_dc_stderr_per_Pa", "j0_dc_stderr_per_pa"),
)


_DAQMX_CODE = re.compile(r"DAQmx error (-?\d+)")


def error_fields(error: str) -> dict:
    """Machine-readable parts of a failed session's one-line error: the NI-DAQmx error code
    (``daqmx_error_code``) when a DAQ call failed.  The code travels as text through the
    driver's and the learner's results (the actions carry a message only), in the fixed form
    ``DAQmx error <code>`` written by :class:`nbvs_ros.backends.hardware.faults.DaqFault`."""
    m = _DAQMX_CODE.search(error)
    return {"daqmx_error_code": int(m.group(1))} if m else {}


def uncertainty_keys(prony) -> dict:
    """The budget keys a PronySeries message provides (none before the fields exist).

    NaN (unknown) becomes None in the JSON.
    """
    out: dict = {}
    for key, name in UNCERTAINTY_KEYS:
        v = getattr(prony, name, None)
        if v is not None:
            out[key] = None if v != v else float(v)
    unknown = getattr(prony, "unknown_calibration_sources", None)
    if unknown is not None:
        out["unknown_calibration_sources"] = list(unknown)
    return out


def session_rheology(prony, spectrum) -> dict:
    """The ``rheology`` and ``relaxation`` blocks of the estimator's result messages.

    The same builder as ``nbvs analyze --json`` (:func:`core.model.rheology.rheology_blocks`), on
    the same frequencies (40 log-spaced over the spectrum's band) and times (the creep grid),
    so for a recorded session the values equal those of ``nbvs analyze BAG``.  The message
    carries no parameter covariance: the stderr arrays are None (``stderr_basis``
    'unavailable'); ``calibration_relative_stderr`` is the budget's common relative error.
    Both blocks are None when the message holds no usable series.
    """
    try:
        series = prony_series(prony)
        f = rheology_frequencies_Hz(np.asarray(spectrum.frequency_hz, dtype=float))
        k = getattr(prony, "calibration_relative_stderr", None)
        return rheology_blocks(
            series, f, creep_time_grid(series), None, calibration_relative_stderr=k
        )
    except ValueError:
        return {"rheology": None, "relaxation": None}


def summary(opts: SessionOptions, learned, est, hard_id: str, wall_s: float) -> dict:
    its = [
        {
            "iteration": r.iteration,
            "e2_percent": r.e2_percent,
            "einf_percent": r.einf_percent,
            "e2_ac_percent": r.e2_ac_percent,
            "einf_ac_percent": r.einf_ac_percent,
            "run_id": r.run_id,
            "guarded_bins": r.guarded_noise_bins + r.guarded_clipped_bins,
        }
        for r in learned.history
    ]
    p = est.prony
    return {
        "session_id": opts.session_id,
        "miic": {"iterations": its, "best_run_id": learned.best_run_id},
        "hard_run_id": hard_id,
        "order": p.order,
        "requested_order": opts.order,
        "method": p.method,
        "prony": prony_dict(p),
        "paper": prony_dict(est.prony_paper) if est.prony_paper.order else None,
        "instantaneous_modulus_Pa": p.instantaneous_modulus_pa,
        "relaxed_modulus_Pa": p.relaxed_modulus_pa,
        **uncertainty_keys(p),
        "indenter": getattr(p, "indenter", "") or "paraboloid",
        "warnings": warnings_of(p),
        "spectrum": {
            "n_points": len(est.spectrum.frequency_hz),
            "n_spikes": int(sum(est.spectrum.spike)),
        },
        **session_rheology(p, est.spectrum),
        "wall_time_s": wall_s,
    }


def _pair(ac: float, whole: float) -> str:
    """One Table I cell: the AC-part figure, then the whole-signal one in brackets (17 wide)."""
    return f"{ac:>8.2f} ({whole:>6.2f})"


def format_tables(result: dict) -> str:
    """Table I (errors per iteration) and Table II (Prony parameters) as text.

    Table I shows the AC-part errors first (relative to z_d - mean(z_d): the figures
    comparable with the paper's Table I and the ones the learner's stop rules use) and the
    whole-signal errors (relative to z_d with its preload, diluted ~6x) in brackets.
    """
    its = result["miic"]["iterations"]
    lines = [
        "",
        "TABLE I  Tracking performance of MIIC: AC part, re z_d - mean, as in the paper "
        "(whole signal, incl. preload, in brackets)",
        "Iter. No. " + "".join(f"{r['iteration']:>17d}" for r in its),
        "Einf (%)  " + "".join(_pair(r["einf_ac_percent"], r["einf_percent"]) for r in its),
        "E2 (%)    " + "".join(_pair(r["e2_ac_percent"], r["e2_percent"]) for r in its),
        "",
    ]
    p, q = result["prony"], result.get("paper")
    lines += [
        f"TABLE II  Prony series, order {result['order']} "
        f"(joint fit +- standard error; paper method: real/imag averaged)",
        f"{'Param.':<12}{'joint fit':>12}{'stderr':>11}{'paper avg':>12}",
    ]
    rows = [("J0 (1/Pa)", p["J0"], p["J0_stderr"], q["J0"] if q else None)]
    for i in range(len(p["J"])):
        rows.append(
            (
                f"J{i + 1} (1/Pa)",
                p["J"][i],
                p["J_stderr"][i] if p["J_stderr"] else 0,
                q["J"][i] if q and i < len(q["J"]) else None,
            )
        )
    for i in range(len(p["tau"])):
        rows.append(
            (
                f"tau{i + 1} (s)",
                p["tau"][i],
                p["tau_stderr"][i] if p["tau_stderr"] else 0,
                q["tau"][i] if q and i < len(q["tau"]) else None,
            )
        )
    for name, v, e, a in rows:
        lines.append(f"{name:<12}{v:>12.4g}{e:>11.2g}{'' if a is None else f'{a:.4g}':>12}")
    lines += [
        "",
        f"instantaneous modulus 1/J(0):   {result['instantaneous_modulus_Pa'] / 1e6:.4f} MPa",
        f"relaxed modulus 1/J(inf):       {result['relaxed_modulus_Pa'] / 1e6:.4f} MPa",
    ]
    for e, label in (("instantaneous", "E(0)"), ("relaxed", "E(inf)")):
        parts = [
            result.get(f"{e}_modulus_{kind}stderr_Pa") for kind in ("", "calibration_", "total_")
        ]
        if any(v is not None for v in parts):
            lines.append(
                f"  {label} stderr (MPa, statistical / calibration / total): "
                + " / ".join("NA" if v is None else f"{v / 1e6:.2g}" for v in parts)
            )
    return "\n".join(lines)


def calibration_table(result: dict) -> str:
    """The cantilever calibration of a session as text (``nbvs calibrate``, ``--calibrate``)."""
    c = result.get("calibration")
    if not c:
        return ""
    k, sk = c["spring_constant_N_per_m"], c["spring_constant_N_per_m_stderr"]
    s, ss = c["sensitivity_m_per_V"], c["sensitivity_m_per_V_stderr"]
    lines = [
        "",
        "CANTILEVER CALIBRATION (force curve on the hard reference + thermal tune)",
        f"  spring constant K_t  {k:.5g} +- {sk:.2g} N/m ({100 * sk / k:.2f} %)",
        f"  sensitivity C_t      {s * 1e9:.5g} +- {ss * 1e9:.2g} nm/V ({100 * ss / s:.3f} %), "
        f"R^2 {c['sensitivity_r_squared']:.6f} over {c['sensitivity_points']} points",
        f"  resonance f0         {c['f0_Hz'] / 1e3:.5g} +- {c['f0_Hz_stderr'] / 1e3:.2g} kHz, "
        f"Q {c['Q']:.4g} +- {c['Q_stderr']:.2g}",
        f"  temperature          {c['temperature_K']:g} K; optical-lever factor "
        f"{c['optical_lever_factor']:.4f}; thermal fit reduced chi2 "
        f"{c['thermal_fit_reduced_chi2']:.2f}",
    ]
    if c.get("approach"):
        a = c["approach"]
        lines.append(
            f"  approach             contact at z = {a['contact_z_m']:.5g} m, "
            f"{a['final_force_N']:.3g} N after {a['steps']} steps "
            f"(overshoot {100 * a['overshoot_fraction']:+.1f} %)"
        )
    lines.append("  applied to the deflection sensor: " + ("yes" if c.get("applied") else "no"))
    return "\n".join(lines)
