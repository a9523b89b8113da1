"""The graph's contract: node registry, topic/service/action names, their types and QoS.

ROS-free on purpose (stdlib only): ``setup.py`` reads the node registry from this file to
make the executables, the launcher starts the registry's nodes, the session waits for them,
and the bag tools name topics - none of them needs rclpy for that.  The rclpy
``QoSProfile`` of a :class:`QosSpec` is built on first use by :meth:`QosSpec.profile`.

Naming: Python identifiers carry their unit in its SI spelling (``sample_rate_Hz``,
``force_N``); ROS parameter and message field names are the same words in lower case
(``sample_rate_hz``), as ROS requires.  :func:`ros_name` is that mapping, the only one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


def ros_name(identifier: str) -> str:
    """The ROS parameter / message field name of a Python identifier (``sample_rate_Hz`` ->
    ``sample_rate_hz``)."""
    return identifier.lower()


# ------------------------------------------------------------------------------- nodes


@dataclass(frozen=True)
class NodeSpec:
    """One node executable of the package.

    role: ``rig`` (stands in for hardware; started by ``nbvs launch --sim``), ``hardware``
    (drives a real rig in the sim plant's place; started only when asked for, e.g.
    ``start_graph(rig=("daq_rig",))``), ``graph`` (always started by the launcher), ``tool``
    (run by hand, e.g. bag_analysis).
    lifecycle: a managed node the session configures and activates (in registry order).
    required: a session cannot run without it (its death fails the session).
    """

    name: str
    role: str
    lifecycle: bool = False
    required: bool = False

    @property
    def entry_point(self) -> str:
        return f"nbvs_ros.nodes.{self.name}:main"


#: Every node, in start order (the rig first, the recorder before anything it records).
NODES: tuple[NodeSpec, ...] = (
    NodeSpec("sim_plant", "rig"),
    # Serves /nbvs/select_surface: the stage moves the sample, not the plant.  Its ``sim``
    # backend (the default config) moves the simulated plant's stage; ``daq``/``manual``
    # serve a real rig (started with the real rig's node in sim_plant's place).
    NodeSpec("xy_stage", "rig"),
    NodeSpec("recorder", "graph"),
    NodeSpec("trajectory_server", "graph", required=True),
    NodeSpec("deflection_sensor", "graph", lifecycle=True, required=True),
    NodeSpec("z_piezo_driver", "graph", lifecycle=True, required=True),
    NodeSpec("miic_learner", "graph", required=True),
    NodeSpec("compliance_estimator", "graph", required=True),
    # Approach, force-curve sensitivity, thermal tune and withdraw (actions); needs the
    # stage's z axis and the rig's /nbvs/rig/acquire.  Not required: a session without
    # --calibrate never calls it.
    NodeSpec("probe_controller", "graph"),
    NodeSpec("bag_analysis", "tool"),
    NodeSpec("daq_rig", "hardware"),
)
NODE_NAMES: tuple[str, ...] = tuple(n.name for n in NODES)
#: Nodes the launcher starts: the rig stand-ins (only with ``--sim``) and the graph.
RIG_NODES: tuple[str, ...] = tuple(n.name for n in NODES if n.role == "rig")
GRAPH_NODES: tuple[str, ...] = tuple(n.name for n in NODES if n.role == "graph")
LAUNCHED_NODES: tuple[str, ...] = RIG_NODES + GRAPH_NODES
#: Nodes that take the rig stand-ins' place on a real rig (started only when asked for).
HARDWARE_NODES: tuple[str, ...] = tuple(n.name for n in NODES if n.role == "hardware")
LIFECYCLE_NODES: tuple[str, ...] = tuple(n.name for n in NODES if n.lifecycle)
REQUIRED_NODES: tuple[str, ...] = tuple(n.name for n in NODES if n.required)


# ------------------------------------------------------------------------------- QoS


@dataclass(frozen=True)
class QosSpec:
    """A QoS profile without rclpy: keep-last ``depth``, reliability, durability."""

    depth: int
    reliable: bool = True
    transient_local: bool = False

    def profile(self) -> Any:
        """The rclpy ``QoSProfile`` (built once per spec)."""
        cached = _PROFILES.get(self)
        if cached is None:
            # rclpy only when asked: a ROS-free layer
            from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: PLC0415

            cached = _PROFILES[self] = QoSProfile(
                depth=self.depth,
                history=HistoryPolicy.KEEP_LAST,
                reliability=ReliabilityPolicy.RELIABLE
                if self.reliable
                else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL
                if self.transient_local
                else DurabilityPolicy.VOLATILE,
            )
        return cached


_PROFILES: dict[QosSpec, Any] = {}

#: Measured blocks: reliable, a deep history (500 blocks = 50 s at 5 000 samples/block,
#: 50 kHz) and transient-local durability.  Volatile keep-all loses the first blocks of a run
#: whenever a subscriber matches a few hundred ms late (DDS discovery is per participant pair,
#: and the graph the session sees is not the match state inside the other nodes):
#: transient-local hands a late reader what it missed.  Keep-all cannot be combined with it
#: (unbounded history), and 500 blocks of lag would need a reader stalled for ~50 s of data.
#: A reader that (re)starts late also receives older runs' blocks: consumers select runs by id.
BLOCK_QOS = QosSpec(depth=500, transient_local=True)
#: Piezo commands: the same QoS (a volatile command stream lost the first blocks of a run
#: when the plant matched the driver late).  The history would hand a rig node that
#: (re)starts late the previous runs' commands: the rig side ignores blocks stamped before it
#: started (see sim_plant), so old commands are never played.
COMMAND_QOS = BLOCK_QOS
#: Latched state (current trajectory, last result): late joiners get the last message.
LATCHED_QOS = QosSpec(depth=1, transient_local=True)
#: Per-iteration reports and other events: reliable, generous depth.
EVENT_QOS = QosSpec(depth=100)
#: Per-iteration reports (/nbvs/miic/iteration): reliable and transient-local, depth 100.
#: Volatile, a recorder the learner matched late (seen in loaded CI runs: the bag had every
#: transient-local block and latched topic but none of a short session's reports) lost them.
#: Readers select reports by run id (the session client does); volatile readers still match.
ITERATION_QOS = QosSpec(depth=100, transient_local=True)
#: The actions' ``<action>/_action/feedback``: our servers offer it reliable and
#: transient-local, depth 100 (rclpy's default is volatile, depth 10: a recorder whose reader
#: the server matched late - seconds under load - lost every feedback message of a short
#: goal).  Action clients' volatile readers are compatible.  ``.../status`` is rclpy's
#: qos_profile_action_status_default (depth 1, transient local).
FEEDBACK_QOS = QosSpec(depth=100, transient_local=True)
ACTION_STATUS_QOS = QosSpec(depth=1, transient_local=True)
#: Calibration records and results (/nbvs/calibration/*): a few per session, each kept for
#: a recorder that matched late (transient local, depth 20).
CALIBRATION_QOS = QosSpec(depth=20, transient_local=True)


# ------------------------------------------------------------------------------- names


class Topics:
    """Every topic, service and action name of the graph (all under /nbvs)."""

    TRAJECTORY = "/nbvs/trajectory"  # Waveform (N), latched
    COMMAND = "/nbvs/piezo/command"  # SignalBlock (V): driver -> backend
    PHOTODIODE = "/nbvs/raw/photodiode"  # SignalBlock (V): rig/sim -> sensor
    DEFLECTION = "/nbvs/deflection"  # SignalBlock (m)
    FORCE = "/nbvs/force"  # SignalBlock (N)
    ITERATION = "/nbvs/miic/iteration"  # IterationReport
    LEARNED_INPUT = "/nbvs/miic/learned_input"  # Waveform (V), latched
    SPECTRUM = "/nbvs/compliance/spectrum"  # ComplianceSpectrum, latched
    PRONY = "/nbvs/compliance/prony"  # PronySeries, latched
    RIG = "/nbvs/rig_parameters"  # RigParameters, latched
    SESSION = "/nbvs/session"  # std_msgs/String JSON events
    RECORDER_STATUS = "/nbvs/recorder/status"  # std_msgs/String JSON, latched
    RIG_FAULT = "/nbvs/rig/fault"  # std_msgs/String JSON {run_id, node, message}: rig -> driver
    # std_msgs/String JSON, latched: the rig's description (backend, transport,
    # nidaqmx_version, device, channels, measured latency_samples, ...) from daq_rig, or
    # {backend: sim, transport: dds, ...} from sim_plant; recorded and put in the session JSON.
    RIG_INFO = "/nbvs/rig/info"
    # srv AcquireSignal: the photodiode alone at a chosen rate, the drive held (sim_plant).
    RIG_ACQUIRE = "/nbvs/rig/acquire"
    # std_msgs/String JSON {event: "node_died", node, exit_status}, latched: `nbvs launch`
    # says which child died before it stops the others (clients name it without guessing).
    GRAPH_EVENTS = "/nbvs/graph/events"
    GENERATE_TRAJECTORY = "/nbvs/generate_trajectory"  # srv GenerateTrajectory
    GET_TRAJECTORY = "/nbvs/get_trajectory"  # srv GetTrajectory
    SELECT_SURFACE = "/nbvs/select_surface"  # srv SelectSurface: served by xy_stage
    # geometry_msgs/PointStamped (m), latched: where the stage is; header.frame_id = the
    # surface it was moved to (soft, hard).  Recorded in every bag: where each run was taken.
    STAGE_POSITION = "/nbvs/stage/position"
    # srv MoveStage: served by xy_stage; z (sample height, larger = smaller gap), xy or xyz.
    STAGE_MOVE = "/nbvs/stage/move"
    STAGE_CONFIRM = "/nbvs/xy_stage/confirm"  # srv std_srvs/Trigger: the operator moved it
    # std_msgs/String JSON {surface, x_m, y_m, position_stamp_ns}, latched: the surface
    # sim_plant simulates after following the stage (private: the sim stage waits for it).
    SIM_PLANT_SURFACE = "/nbvs/sim_plant/surface"
    ESTIMATE = "/nbvs/estimate_compliance"  # srv EstimateCompliance
    EXECUTE = "/nbvs/execute_waveform"  # action ExecuteWaveform
    LEARN = "/nbvs/learn_trajectory"  # action LearnTrajectory
    # -- the probe: approach, calibration, withdraw (probe_controller) --------------------
    APPROACH = "/nbvs/approach"  # action Approach
    CALIBRATE_SENSITIVITY = "/nbvs/calibrate_sensitivity"  # action CalibrateSensitivity
    THERMAL_TUNE = "/nbvs/thermal_tune"  # action ThermalTune
    WITHDRAW = "/nbvs/withdraw"  # action Withdraw
    CAL_FORCE_CURVE = "/nbvs/calibration/force_curve"  # ForceCurve, transient local
    CAL_THERMAL = "/nbvs/calibration/thermal"  # SignalBlock (V): the thermal noise record
    CAL_RESULT = "/nbvs/calibration/result"  # CantileverCalibration, latched


#: Every action of the graph and its type name (their feedback and status are recorded).
ACTIONS: tuple[tuple[str, str], ...] = (
    (Topics.LEARN, "LearnTrajectory"),
    (Topics.EXECUTE, "ExecuteWaveform"),
    (Topics.APPROACH, "Approach"),
    (Topics.CALIBRATE_SENSITIVITY, "CalibrateSensitivity"),
    (Topics.THERMAL_TUNE, "ThermalTune"),
    (Topics.WITHDRAW, "Withdraw"),
)

#: Message type and QoS of every graph topic (the recorder subscribes to these at start-up).
TOPIC_TYPES: dict[str, tuple[str, QosSpec]] = {
    Topics.TRAJECTORY: ("nbvs_msgs/msg/Waveform", LATCHED_QOS),
    Topics.COMMAND: ("nbvs_msgs/msg/SignalBlock", COMMAND_QOS),
    Topics.PHOTODIODE: ("nbvs_msgs/msg/SignalBlock", BLOCK_QOS),
    Topics.DEFLECTION: ("nbvs_msgs/msg/SignalBlock", BLOCK_QOS),
    Topics.FORCE: ("nbvs_msgs/msg/SignalBlock", BLOCK_QOS),
    Topics.ITERATION: ("nbvs_msgs/msg/IterationReport", ITERATION_QOS),
    Topics.LEARNED_INPUT: ("nbvs_msgs/msg/Waveform", LATCHED_QOS),
    Topics.SPECTRUM: ("nbvs_msgs/msg/ComplianceSpectrum", LATCHED_QOS),
    Topics.PRONY: ("nbvs_msgs/msg/PronySeries", LATCHED_QOS),
    Topics.RIG: ("nbvs_msgs/msg/RigParameters", LATCHED_QOS),
    Topics.SESSION: ("std_msgs/msg/String", EVENT_QOS),
    Topics.STAGE_POSITION: ("geometry_msgs/msg/PointStamped", LATCHED_QOS),
    Topics.RIG_INFO: ("std_msgs/msg/String", LATCHED_QOS),
    Topics.CAL_FORCE_CURVE: ("nbvs_msgs/msg/ForceCurve", CALIBRATION_QOS),
    Topics.CAL_THERMAL: ("nbvs_msgs/msg/SignalBlock", CALIBRATION_QOS),
    Topics.CAL_RESULT: ("nbvs_msgs/msg/CantileverCalibration", CALIBRATION_QOS),
    **{
        f"{action}/_action/feedback": (f"nbvs_msgs/action/{name}_FeedbackMessage", FEEDBACK_QOS)
        for action, name in ACTIONS
    },
    **{
        f"{action}/_action/status": ("action_msgs/msg/GoalStatusArray", ACTION_STATUS_QOS)
        for action, _ in ACTIONS
    },
}
#: Topics that carry SignalBlock streams (runs of blocks with sample indices).
BLOCK_TOPICS: frozenset[str] = frozenset(
    t for t, (typ, _) in TOPIC_TYPES.items() if typ == "nbvs_msgs/msg/SignalBlock"
)

#: Streams that must be connected end to end before the first run: topic ->
#: (publishing nodes, subscribing nodes).  The rig side of /nbvs/piezo/command and
#: /nbvs/raw/photodiode is the sim_plant here and the DAQ backend's node on a real rig.
STREAM_LINKS: dict[str, tuple[frozenset[str], frozenset[str]]] = {
    Topics.PHOTODIODE: (
        frozenset({"sim_plant"}),
        frozenset({"deflection_sensor", "z_piezo_driver"}),
    ),
    Topics.COMMAND: (frozenset({"z_piezo_driver"}), frozenset({"sim_plant"})),
    Topics.FORCE: (
        frozenset({"deflection_sensor"}),
        frozenset({"miic_learner", "compliance_estimator"}),
    ),
    Topics.DEFLECTION: (frozenset({"deflection_sensor"}), frozenset({"compliance_estimator"})),
    # The actions' feedback goes to the session client (its own reader, matched when it
    # sends the goal) and to the recorder: waited for so that the recorder, subscribed at
    # its start-up, has matched before the first goal (its feedback was missing from bags
    # when left to the recorder's discovery timer on a loaded machine).
    f"{Topics.LEARN}/_action/feedback": (frozenset({"miic_learner"}), frozenset()),
    f"{Topics.EXECUTE}/_action/feedback": (frozenset({"z_piezo_driver"}), frozenset()),
}
