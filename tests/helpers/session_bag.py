"""A complete, analysable session bag written with the project's BagWriter (synthetic runs)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def write_session_bag(
    bag_dir: Path,
    session_id: str,
    parameters_json: str = "{}",
    *,
    tip=None,
    duration_s: float = 0.5,
    extra=None,
) -> None:
    """A complete, analysable session bag (synthetic Lee-Radok runs) for ``session_id``.

    ``tip``: the indenter of the synthetic sample (default the paper's sphere); what the bag
    says about the indenter is only what ``parameters_json`` holds (as a recorder writes it).
    ``extra(writer, put)``: writes more topics before the 'end' event (e.g. a calibration).
    """
    from nbvs_msgs.msg import IterationReport, RigParameters, Waveform
    from std_msgs.msg import String

    from nbvs_ros.bag import BagWriter, serialize
    from nbvs_ros.core.physics.synthetic import synthetic_record
    from nbvs_ros.graph import BLOCK_QOS, EVENT_QOS, LATCHED_QOS, Topics
    from nbvs_ros.msgconv import make_block, to_float_array

    fs, k, c = 50e3, 0.065, 85e-9  # Hz, N/m, m/V
    force, h = synthetic_record(duration_s=duration_s, seed=3, tip=tip)
    d_hard = force / k  # the cantilever deflection (m) on a rigid reference
    d_soft = d_hard - h  # Eq. 7: h = d_H - d_S
    u = np.linspace(0.0, 1.0, force.size)
    # the force measured on the soft run tracks the desired one to ~0.1 % (not exactly)
    measured = force + 0.5e-12 * np.random.default_rng(4).standard_normal(force.size)
    soft, hard = f"{session_id}-it01-soft", f"{session_id}-hard"
    t = 1_797_000_000_000_000_000
    with BagWriter(bag_dir) as w:
        w.add_topic(Topics.SESSION, "std_msgs/msg/String", [EVENT_QOS.profile()])
        w.add_topic(Topics.TRAJECTORY, "nbvs_msgs/msg/Waveform", [LATCHED_QOS.profile()])
        w.add_topic(Topics.RIG, "nbvs_msgs/msg/RigParameters", [LATCHED_QOS.profile()])
        w.add_topic(Topics.ITERATION, "nbvs_msgs/msg/IterationReport", [EVENT_QOS.profile()])
        for topic in (Topics.COMMAND, Topics.DEFLECTION, Topics.FORCE):
            w.add_topic(topic, "nbvs_msgs/msg/SignalBlock", [BLOCK_QOS.profile()])

        def put(topic: str, msg) -> None:
            nonlocal t
            t += 1000
            w.write(topic, serialize(msg), t)

        start = {"event": "start", "session_id": session_id, "options": {"order": 2}}
        put(Topics.SESSION, String(data=json.dumps(start)))
        wf = Waveform(waveform_id="traj-0001", kind="white_noise", unit="N")
        wf.sample_rate_hz, wf.cutoff_hz, wf.samples = fs, 4500.0, to_float_array(force)
        put(Topics.TRAJECTORY, wf)
        rig = RigParameters(session_id=session_id, spring_constant_n_per_m=k)
        rig.sensitivity_m_per_v, rig.tip_radius_m, rig.poisson_ratio = c, 57e-9, 0.5
        rig.sample_rate_hz, rig.cutoff_hz, rig.backend = fs, 4500.0, "sim"
        rig.parameters_json = parameters_json
        put(Topics.RIG, rig)
        for run_id, surface, defl in ((soft, "soft", d_soft), (hard, "hard", d_hard)):
            for topic, signal, unit, data in (
                (Topics.COMMAND, "command", "V", u),
                (Topics.DEFLECTION, "deflection", "m", defl),
                (Topics.FORCE, "force", "N", measured if surface == "soft" else defl * k),
            ):
                put(
                    topic,
                    make_block(
                        run_id,
                        signal,
                        unit,
                        data,
                        first_sample_index=0,
                        sample_rate_hz=fs,
                        block_index=0,
                        last=True,
                        record_length=data.size,
                        surface=surface,
                    ),
                )
        put(Topics.ITERATION, IterationReport(iteration=1, run_id=soft, e2_percent=1.0))
        if extra is not None:
            extra(w, put)
        summary = {"hard_run_id": hard, "miic": {"best_run_id": soft}, "requested_order": 2}
        end = {"event": "end", "session_id": session_id, "summary": summary}
        put(Topics.SESSION, String(data=json.dumps(end)))
