"""Synthetic cantilever-calibration topics (closed forms) written with the project's BagWriter.

The truths: a rigid-contact ramp V = V_FREE + max(0, z - Z_C) / C_T (InvOLS C_T), and a
thermal record of a lever of stiffness K_T (core.physics.cantilever.thermal_photodiode_record),
whose
mean square is beta k_B T / (K_T C_T^2) (Butt & Jaschke).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

K_T = 0.08  # N/m, the true lever
K_T_STDERR = 0.0009
C_T = 70e-9  # m/V
C_T_STDERR = 1.2e-12
K_NOMINAL, C_NOMINAL = 0.065, 85e-9  # what the sensor held before
F0_HZ, Q = 30e3, 20.0
T_K = 298.15
V_FREE = 0.02  # V
Z_C = 1.0e-6  # m
Z = np.linspace(0.9e-6, 1.2e-6, 31)
V = V_FREE + np.maximum(0.0, Z - Z_C) / C_T
SEM = np.full(Z.size, 1e-4)
FITTED = (Z >= 1.05e-6) & (Z <= 1.17e-6)
THERMAL_RATE_HZ = 250e3
THERMAL_SAMPLES = 2**18
BLOCK = 50_000


def thermal_record(seed: int = 7) -> np.ndarray:
    from nbvs_ros.core.physics.cantilever import Cantilever, thermal_photodiode_record

    lever = Cantilever(K_T, F0_HZ, Q, T_K)
    return thermal_photodiode_record(
        lever, C_T, THERMAL_RATE_HZ, THERMAL_SAMPLES, np.random.default_rng(seed)
    )


def true_amplitude_V2_per_Hz() -> float:
    """A of the SHO PSD whose area pi A f0 Q / 2 is beta k_B T / (K C^2)."""
    from nbvs_ros.core.physics.cantilever import BOLTZMANN_J_PER_K, optical_lever_factor

    ms = optical_lever_factor(1) * BOLTZMANN_J_PER_K * T_K / (K_T * C_T**2)
    return 2 * ms / (math.pi * F0_HZ * Q)


def details(**over) -> dict:
    d = {
        "band_Hz": [10e3, 90e3],
        "floor_V2_per_Hz": 0.0,
        "amplitude_V2_per_Hz": true_amplitude_V2_per_Hz(),
        "n_averages": 30.0,
        "temperature_stderr_K": 0.5,
        "spring_constant_nominal_N_per_m": K_NOMINAL,
    }
    d.update(over)
    return d


def write_calibration_topics(
    w,
    put,
    session_id: str,
    *,
    result: dict | None = None,
    details_json: str | None = None,
    thermal: np.ndarray | None = None,
    drop_block: int | None = None,
    curve: dict | None = None,
    with_result: bool = True,
) -> None:
    """Add the three calibration topics to an open BagWriter (``put(topic, msg)`` writes)."""
    from nbvs_msgs.msg import CantileverCalibration, ForceCurve

    from nbvs_ros.graph import CALIBRATION_QOS, Topics
    from nbvs_ros.msgconv import make_block

    for topic, typ in (
        (Topics.CAL_FORCE_CURVE, "nbvs_msgs/msg/ForceCurve"),
        (Topics.CAL_THERMAL, "nbvs_msgs/msg/SignalBlock"),
        (Topics.CAL_RESULT, "nbvs_msgs/msg/CantileverCalibration"),
    ):
        w.add_topic(topic, typ, [CALIBRATION_QOS.profile()])
    fc = {
        "session_id": session_id,
        "curve_id": f"{session_id}-sensitivity",
        "surface": "hard",
        "z_m": Z.tolist(),
        "photodiode_v": V.tolist(),
        "photodiode_sem_v": SEM.tolist(),
        "samples_per_point": 200,
        "sample_rate_hz": 50e3,
        "fitted": [bool(b) for b in FITTED],
        "contact_z_m": Z_C,
        "slope_v_per_m": 1.0 / C_T,
    }
    fc.update(curve or {})
    put(Topics.CAL_FORCE_CURVE, ForceCurve(**fc))
    v = thermal_record() if thermal is None else thermal
    run_id = f"{session_id}-thermal"
    for i, a in enumerate(range(0, v.size, BLOCK)):
        if i == drop_block:
            continue
        put(
            Topics.CAL_THERMAL,
            make_block(
                run_id,
                "photodiode",
                "V",
                v[a : a + BLOCK],
                first_sample_index=a,
                sample_rate_hz=THERMAL_RATE_HZ,
                block_index=i,
                last=a + BLOCK >= v.size,
                record_length=v.size,
                surface="free",
            ),
        )
    if not with_result:
        return
    r = {
        "session_id": session_id,
        "method": "thermal_sho",
        "sensitivity_m_per_v": C_T,
        "sensitivity_stderr_m_per_v": C_T_STDERR,
        "spring_constant_n_per_m": K_T,
        "spring_constant_stderr_n_per_m": K_T_STDERR,
        "f0_hz": F0_HZ,
        "f0_stderr_hz": 9.0,
        "q": Q,
        "q_stderr": 0.25,
        "temperature_k": T_K,
        "optical_lever_factor": 0.8174,
        "fit_reduced_chi2": 1.02,
        "thermal_record_id": run_id,
        "details_json": json.dumps(details()) if details_json is None else details_json,
    }
    r.update(result or {})
    put(Topics.CAL_RESULT, CantileverCalibration(**r))


def write_calibration_bag(bag_dir: Path, session_id: str = "s20261215T000000-cal", **kw) -> Path:
    """A calibration-only bag as ``nbvs calibrate`` records it (start/end events, the
    sensor's rig parameters before the calibration, the calibration topics)."""
    from nbvs_msgs.msg import RigParameters
    from std_msgs.msg import String

    from nbvs_ros.bag import BagWriter, serialize
    from nbvs_ros.graph import EVENT_QOS, LATCHED_QOS, Topics

    t = 1_797_000_000_000_000_000
    with BagWriter(bag_dir) as w:
        w.add_topic(Topics.SESSION, "std_msgs/msg/String", [EVENT_QOS.profile()])
        w.add_topic(Topics.RIG, "nbvs_msgs/msg/RigParameters", [LATCHED_QOS.profile()])

        def put(topic: str, msg) -> None:
            nonlocal t
            t += 1000
            w.write(topic, serialize(msg), t)

        start = {"event": "start", "session_id": session_id, "options": {"calibrate_only": True}}
        put(Topics.SESSION, String(data=json.dumps(start)))
        rig = RigParameters(session_id=session_id, spring_constant_n_per_m=K_NOMINAL)
        rig.sensitivity_m_per_v, rig.tip_radius_m, rig.poisson_ratio = C_NOMINAL, 57e-9, 0.5
        rig.parameters_json = json.dumps({"deflection_sensor": {"gain": 1.0}})
        put(Topics.RIG, rig)
        write_calibration_topics(w, put, session_id, **kw)
        end = {"event": "end", "session_id": session_id, "summary": {"kind": "calibration"}}
        put(Topics.SESSION, String(data=json.dumps(end)))
    return bag_dir
