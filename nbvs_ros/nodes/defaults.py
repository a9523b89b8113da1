"""The defaults of the node parameters that set no core dataclass field: one table.

CONTRIBUTING: a parameter's default comes from a config dataclass, never a literal in the
node.  Parameters that set a core dataclass field take it with
:func:`~nbvs_ros.nodes.params.field_param` (the rig's values in ``core/model/rig.py`` and the
core dataclasses); the node-only settings (bounds of a server, periods of a recorder, the
"as recorded" sentinels of the offline analysis) are the fields below, one frozen dataclass
per node, named as the ROS parameters (with their unit).  ``tests/test_defaults.py`` checks
that no node declares a literal default and that ``config/<node>.yaml`` ships these values.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CalibrationStderrDefaults:
    """Standard errors of the calibration for the uncertainty budget (0 = unknown)."""

    spring_constant_stderr_n_per_m: float = 0.0
    sensitivity_stderr_m_per_v: float = 0.0


@dataclass(frozen=True)
class RecorderDefaults:
    """recorder: one MCAP bag per session."""

    client_timeout_s: float = 5.0
    bag_root: str = "bags"
    topic_regex: str = r"^/nbvs/"
    chunk_size_bytes: int = 2 * 1024 * 1024
    discovery_period_s: float = 1.0
    flush_period_s: float = 0.1
    drain_s: float = 10.0


@dataclass(frozen=True)
class TrajectoryServerDefaults:
    """trajectory_server: bounds of what it generates and keeps."""

    max_samples: int = 10_000_000
    max_stored_bytes: int = 256 * 2**20


@dataclass(frozen=True)
class EstimatorDefaults:
    """compliance_estimator: the uncertainty budget's indenter errors, the fit's settings
    (those of :func:`nbvs_ros.core.identification.analysis.analyze_records`) and memory."""

    tip_radius_stderr_m: float = 0.0
    poisson_ratio_stderr: float = 0.0
    bins_per_decade: float = 20.0
    max_order: int = 6
    static_indentation: str = "given"
    keep_runs: int = 24


@dataclass(frozen=True)
class LearnerDefaults:
    """miic_learner: how each run is played (pre-roll, ramp, static hold staircase)."""

    preroll_s: float = 1.0
    ramp_s: float = 0.1
    hold_max_v: float = 40.0
    hold_levels: int = 21
    hold_step_s: float = 0.1
    run_timeout_s: float = 60.0


@dataclass(frozen=True)
class BagAnalysisDefaults:
    """bag_analysis: every override "as recorded" ('' / 0 / -1), no report, exit when done."""

    bag_path: str = ""
    order: int = -1
    method: str = ""
    indenter: str = ""
    tip_radius_m: float = 0.0
    half_angle_deg: float = 0.0
    punch_radius_m: float = 0.0
    poisson_ratio: float = -1.0
    report_dir: str = ""
    keep_alive: bool = False


@dataclass(frozen=True)
class DriverDefaults:
    """z_piezo_driver: drive limits, blocks and timeouts."""

    backend: str = "sim"
    v_min: float = -10.0
    v_max: float = 150.0
    max_slew_v_per_s: float = 5.0e6
    block_samples: int = 5000
    window_blocks: int = 8
    ack_timeout_s: float = 5.0
    ramp_down_s: float = 0.05
    max_run_s: float = 600.0


@dataclass(frozen=True)
class DaqRigDefaults:
    """daq_rig: the amplifier, the output buffer and the latency probe."""

    amplifier_gain_v_per_v: float = 15.0
    prefill_blocks: int = 4
    ramp_down_s: float = 0.05
    latency_probe_amplitude_v: float = 0.05
    latency_probe_samples: int = 2000


@dataclass(frozen=True)
class SimPlantDefaults:
    """sim_plant: the settings of the simulated rig that set no core field."""

    hard_reference_stiffness_n_per_m: float = 0.0
    sample_map_file: str = ""
    realtime: bool = False


@dataclass(frozen=True)
class RigSideDefaults:
    """Every rig node (sim_plant, daq_rig): the command-stream watchdog."""

    watchdog_s: float = 3.0
