"""sim_plant: the simulated rig (piezo hysteresis, z dynamics, cantilever, contact, photodiode).

Subscribes command blocks (V) on ``/nbvs/piezo/command``, runs
:class:`nbvs_ros.core.physics.plant.PlantSimulator` block by block and publishes the photodiode
blocks (V) on ``/nbvs/raw/photodiode``, sample for sample with the same run id and indices.
Block 0 of a run starts from rest (retract and re-approach).  The plant follows the sample
stage: it subscribes the latched ``/nbvs/stage/position`` (published by the ``xy_stage``
node, which serves ``/nbvs/select_surface``) and knows which surface is under the tip only
from where the stage is: the hard reference from stage x >= ``hard_reference_x_m`` (the
sample holder's layout), the soft sample below; the position's label is never read.  Every
stage move retracts and re-approaches the tip; a move during a run ends the run (the tip
would be dragged across the sample) with a fault.  After each move the plant answers on
its private latched ``/nbvs/sim_plant/surface`` (JSON: surface, x_m, y_m,
position_stamp_ns), which xy_stage's ``sim`` backend waits for.  ``initial_surface`` holds
until a stage position arrives.  The soft sample's contact is the
Lee-Radok law of the simulated indenter (``indenter``: paraboloid, cone or flat punch, with
``tip_radius_m`` / ``half_angle_deg`` / ``punch_radius_m`` and ``poisson_ratio``), its
material the ``prony_*`` series - or, with ``sample_map_file`` (a YAML file of
:mod:`nbvs_ros.io.sample_map`, e.g. ``config/samples/two_materials.yaml``), the material at
the stage's (x, y): every lateral move on the soft side rebuilds the simulated rig with it
(same noise generator and surface position; ``material`` in ``/nbvs/sim_plant/surface``).  The rig
itself is set by ``z_dc_gain_m_per_v`` and the per-mode lists ``z_mode_frequency_hz``,
``z_mode_damping_ratio``, ``z_mode_weight`` (one entry per mode), the Prandtl-Ishlinskii
lists ``hysteresis_thresholds_v`` / ``hysteresis_weights`` and the hard reference's contact
stiffness ``hard_reference_stiffness_n_per_m`` (0 = rigid); lists of unequal length or with
values out of range are refused at start-up with one line (``nbvs_ros.io.rig_file`` writes
them all from one rig description).  Runs as
fast as blocks arrive, or paced at real time (``realtime: true``).  A watchdog ramps the
simulated piezo to 0 V when the command stream stops mid-run (the driver died), as a DAQ
output watchdog would.  A run commanded at another sample rate than the plant's, or with a
sample gap, is refused; every refusal is published on ``/nbvs/rig/fault`` (JSON: run_id,
node, message), so the driver fails the run at once with the cause instead of waiting for
acknowledgements.

The stage's z (``point.z``, sample height) moves the surface: the piezo travel at first
contact is ``surface_position_m`` - z (``surface_position_m`` > 0: the tip starts that far
above the surface at 0 V).  A z move between runs keeps the contact history (time and creep
go on); a lateral move resets it.  ``/nbvs/rig/acquire`` (nbvs_msgs/AcquireSignal, refused
while a run plays) records the photodiode alone at up to ``max_acquire_rate_hz`` and
``max_acquire_samples``: the drive held at its last value, the plant simulated at its own
rate for the record's duration (sample-and-hold to the asked rate), the runs' white noise
density, and for a free tip the lever's thermal motion (``cantilever_resonance_hz``,
``cantilever_quality_factor``, ``temperature_k``) plus the static van der Waals pull
(``hamaker_constant_j``; a snapped-in tip counts as in contact at the surface).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import replace
from typing import Any

import numpy as np
from geometry_msgs.msg import PointStamped
from nbvs_msgs.msg import SignalBlock
from nbvs_msgs.srv import AcquireSignal
from rclpy.node import Node
from std_msgs.msg import String

from ..core.model.indenter import Indenter
from ..core.model.prony import PronySeries
from ..core.model.rig import HARD_REFERENCE_FROM_X_M, TABLE_II_AVERAGE, Calibration
from ..core.model.waveform import ramp_down
from ..core.physics.cantilever import (
    Cantilever,
    thermal_photodiode_record,
    van_der_waals_deflection_m,
)
from ..core.physics.hysteresis import HysteresisParams
from ..core.physics.plant import SURFACES, PlantConfig, PlantSimulator
from ..core.physics.zdynamics import ZDynamics, ZMode
from ..graph import BLOCK_QOS, COMMAND_QOS, EVENT_QOS, LATCHED_QOS, Topics
from ..io.sample_map import SampleMap, SampleMapError, load_sample_map
from ..msgconv import derived_block, make_block
from ..stream import block_data
from .acquire import acquire_request_problem
from .guard import guarded_service
from .params import Param, core_kwargs, declare, field_param, indenter_params
from .runner import run_node

_D = PlantConfig()
_PARAMS = (
    field_param(_D, "sample_rate_Hz", "DAC/ADC sample rate", "Hz", 1.0, 1e8),
    field_param(
        _D, "oversampling", "internal substeps M per sample (>= 8 advised)", min=1, max=1024
    ),
    field_param(_D, "noise_V_rms", "photodiode noise", "V", 0.0, 1.0),
    field_param(_D, "seed", "noise seed", min=0, max=2**31 - 1),
    field_param(
        _D.calibration,
        "spring_constant_N_per_m",
        "cantilever stiffness K_t of the simulated rig",
        "N/m",
        1e-4,
        1e3,
    ),
    field_param(
        _D.calibration,
        "sensitivity_m_per_V",
        "photodiode sensitivity C_t of the simulated rig",
        "m/V",
        1e-12,
        1e-3,
    ),
    *indenter_params(_D.tip),
    Param(
        "prony_j0_per_pa",
        TABLE_II_AVERAGE.J0_per_Pa,
        "sample's relaxed compliance J0",
        "1/Pa",
        1e-15,
        1.0,
    ),
    Param("prony_j_per_pa", list(TABLE_II_AVERAGE.J_per_Pa), "sample's Prony J_i", "1/Pa"),
    Param("prony_tau_s", list(TABLE_II_AVERAGE.tau_s), "sample's retardation times", "s"),
    field_param(_D, "surface_position_m", "piezo travel at first contact", "m", -1e-3, 1e-3),
    field_param(
        _D.z_dynamics,
        "dc_gain_m_per_V",
        "z-axis DC gain G_dc (piezo travel per hysteresis-output volt)",
        "m/V",
        1e-12,
        1e-3,
        prefix="z_",
    ),
    Param(
        "z_mode_frequency_hz",
        [m.frequency_Hz for m in _D.z_dynamics.modes],
        "natural frequency f_i of each z mode (one entry per mode)",
        "Hz",
        1e-3,
        1e9,
    ),
    Param(
        "z_mode_damping_ratio",
        [m.damping_ratio for m in _D.z_dynamics.modes],
        "damping ratio zeta_i of each z mode (same length as z_mode_frequency_hz)",
        "",
        1e-6,
        9.99,
    ),
    Param(
        "z_mode_weight",
        [m.weight for m in _D.z_dynamics.modes],
        "relative weight g_i of each z mode, normalised to sum 1 (same length)",
        "",
        0.0,
        1e6,
    ),
    Param(
        "hysteresis_thresholds_v",
        list(_D.hysteresis.thresholds_V),
        "Prandtl-Ishlinskii play thresholds r_j (strictly increasing)",
        "V",
        0.0,
        1e4,
    ),
    Param(
        "hysteresis_weights",
        list(_D.hysteresis.weights),
        "Prandtl-Ishlinskii weights w_j, one per threshold (sum = branch slope)",
        "",
        0.0,
        1e3,
    ),
    Param(
        "hard_reference_stiffness_n_per_m",
        0.0,
        "contact stiffness k_h of the hard reference, in series with the lever; 0 = rigid",
        "N/m",
        0.0,
        1e12,
    ),
    Param(
        "hard_reference_x_m",
        HARD_REFERENCE_FROM_X_M,
        "stage x from which the hard reference is under the tip (below it: the soft sample)",
        "m",
        -1.0,
        1.0,
    ),
    Param(
        "sample_map_file",
        "",
        "heterogeneous sample: YAML file of materials by stage position (config/samples/); "
        "empty = a uniform sample of the prony_* parameters",
    ),
    Param(
        "initial_surface",
        "soft",
        "surface under the tip until the stage's position arrives",
        choices=SURFACES,
    ),
    Param(
        "cantilever_resonance_hz",
        30e3,
        "first flexural resonance f0 of the simulated lever (thermal motion of an acquire)",
        "Hz",
        1.0,
        1e8,
    ),
    Param(
        "cantilever_quality_factor",
        20.0,
        "quality factor Q of the lever's first mode (in the medium)",
        "",
        0.01,
        1e6,
    ),
    Param("temperature_k", 298.15, "temperature of the lever (thermal motion)", "K", 1e-3, 1e4),
    Param(
        "hamaker_constant_j",
        0.0,
        "Hamaker constant of tip and surface: static vdW pull of a free tip; 0 = none",
        "J",
        0.0,
        1e-17,
    ),
    Param(
        "max_acquire_samples",
        2_000_000,
        "largest n_samples of /nbvs/rig/acquire (also the most plant samples it simulates)",
        min=1,
        max=100_000_000,
    ),
    Param(
        "max_acquire_rate_hz",
        2e6,
        "highest sample rate of /nbvs/rig/acquire (the photodiode ADC)",
        "Hz",
        1.0,
        1e9,
    ),
    Param("realtime", False, "pace output at the sample rate instead of as fast as possible"),
    Param("watchdog_s", 3.0, "ramp to 0 V when a run's commands stop this long", "s", 0.05, 600.0),
)
#: Acquires of at least this many samples are logged at info level (others at debug).
LOGGED_ACQUIRE_SAMPLES = 10_000
#: Read at every block or timer tick; every other parameter builds the simulated rig once at
#: start-up and is read-only (restart the node to change the rig).
LIVE_PARAMS = ("realtime", "watchdog_s")
PARAMS = tuple(p if p.name in LIVE_PARAMS else replace(p, read_only=True) for p in _PARAMS)


def _same_length(p: dict, names: tuple[str, ...]) -> None:
    """ValueError naming the list parameters whose lengths disagree."""
    lengths = {n: len(p[n]) for n in names}
    if len(set(lengths.values())) > 1 or 0 in lengths.values():
        given = ", ".join(f"{n} has {k}" for n, k in lengths.items())
        raise ValueError(f"{given} entries; give one non-empty entry per item in each list")


def z_dynamics(p: dict) -> ZDynamics:
    """The modal z dynamics of the ``z_*`` parameters (ValueError naming the bad one)."""
    names = ("z_mode_frequency_hz", "z_mode_damping_ratio", "z_mode_weight")
    _same_length(p, names)
    try:
        modes = tuple(
            ZMode(weight=float(g), frequency_Hz=float(f), damping_ratio=float(z))
            for f, z, g in zip(*(p[n] for n in names), strict=True)
        )
        return ZDynamics(dc_gain_m_per_V=p["z_dc_gain_m_per_v"], modes=modes)
    except ValueError as exc:
        raise ValueError(f"{', '.join(names)}: {exc}") from None


def hysteresis(p: dict) -> HysteresisParams:
    """The PI operator of the ``hysteresis_*`` parameters (ValueError naming the bad one)."""
    names = ("hysteresis_thresholds_v", "hysteresis_weights")
    _same_length(p, names)
    try:
        return HysteresisParams(
            thresholds_V=tuple(float(r) for r in p["hysteresis_thresholds_v"]),
            weights=tuple(float(w) for w in p["hysteresis_weights"]),
        )
    except ValueError as exc:
        raise ValueError(f"{', '.join(names)}: {exc}") from None


def plant_config(p: dict) -> PlantConfig:
    k_h = p["hard_reference_stiffness_n_per_m"]
    return PlantConfig(
        z_dynamics=z_dynamics(p),
        hysteresis=hysteresis(p),
        hard_reference_stiffness_N_per_m=k_h if k_h > 0 else math.inf,
        calibration=Calibration(**core_kwargs(Calibration, PARAMS, p)),
        tip=Indenter(**core_kwargs(Indenter, PARAMS, p)),
        prony=PronySeries(
            p["prony_j0_per_pa"], tuple(p["prony_j_per_pa"]), tuple(p["prony_tau_s"])
        ),
        **core_kwargs(PlantConfig, PARAMS, p),
    )


class SimPlant(Node):
    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("sim_plant", **node_kwargs)
        self.p = declare(self, PARAMS)
        try:
            self.config = plant_config(self.p)
        except ValueError as exc:
            from .params import ParameterError

            raise ParameterError(f"sim_plant parameters are inconsistent: {exc}") from None
        self.sample_map: SampleMap | None = None
        if self.p["sample_map_file"]:
            try:
                self.sample_map = load_sample_map(self.p["sample_map_file"])
            except SampleMapError as exc:
                from .params import ParameterError

                raise ParameterError(f"sim_plant.sample_map_file: {exc}") from None
        self.material = ""  # name of the sample map's material under the tip
        self.plant = PlantSimulator(self.config, self.p["initial_surface"])
        # Compile (or load) the numba kernels now, before the node is on the graph: done in
        # the first block's callback it took seconds under load, longer than the driver's
        # ack_timeout_s, and that run failed "not acknowledged" (as SignalChain.warm_up).
        PlantSimulator(replace(self.config, noise_V_rms=0.0)).process(np.zeros(16))
        self.run_id = ""
        self.broken_run = ""  # a run the watchdog ended: its late blocks are refused
        self.stale_run = ""
        self.started_ns = self.get_clock().now().nanoseconds
        self.next_index = 0
        self.in_run = False
        self.last_command_t = 0.0
        self.last_u = 0.0
        self.t0 = 0.0
        self.pub = self.create_publisher(SignalBlock, Topics.PHOTODIODE, BLOCK_QOS.profile())
        self.pub_fault = self.create_publisher(String, Topics.RIG_FAULT, EVENT_QOS.profile())
        self.create_subscription(
            SignalBlock, Topics.COMMAND, self.on_command, COMMAND_QOS.profile()
        )
        self.stage_xy: tuple[float, float] | None = None
        self.stage_z_m = 0.0  # sample height: the surface sits stage_z_m closer to the tip
        self.snapped_logged = False
        self.lever = Cantilever(
            self.config.calibration.spring_constant_N_per_m,
            resonance_Hz=self.p["cantilever_resonance_hz"],
            quality_factor=self.p["cantilever_quality_factor"],
            temperature_K=self.p["temperature_k"],
        )
        self.create_service(AcquireSignal, Topics.RIG_ACQUIRE, self.on_acquire)
        self.pub_surface = self.create_publisher(
            String, Topics.SIM_PLANT_SURFACE, LATCHED_QOS.profile()
        )
        self.create_subscription(
            PointStamped, Topics.STAGE_POSITION, self.on_stage, LATCHED_QOS.profile()
        )
        self.create_timer(0.1, self.watchdog)
        # Which rig this is, latched like daq_rig's, so every session and bag names its rig.
        self.pub_info = self.create_publisher(String, Topics.RIG_INFO, LATCHED_QOS.profile())
        self.pub_info.publish(String(data=json.dumps(self.rig_info())))
        self.get_logger().info(
            f"ready on surface {self.plant.surface!r}, M = {self.config.oversampling}, "
            f"noise {self.config.noise_V_rms * 1e3:g} mV rms, realtime={self.p['realtime']}; "
            f"z {self.config.z_dynamics.dc_gain_m_per_V * 1e9:g} nm/V with "
            f"{len(self.config.z_dynamics.modes)} modes, K_t "
            f"{self.config.calibration.spring_constant_N_per_m:g} N/m, hard reference "
            + (
                "rigid"
                if math.isinf(self.config.hard_reference_stiffness_N_per_m)
                else f"{self.config.hard_reference_stiffness_N_per_m:g} N/m"
            )
        )

    def rig_info(self) -> dict:
        """The rig description latched on /nbvs/rig/info (the simulated plant over DDS)."""
        return {
            "backend": "sim",
            "transport": "dds",
            "latency_samples": 0,
            "sample_rate_hz": self.config.sample_rate_Hz,
            "oversampling": self.config.oversampling,
            "noise_v_rms": self.config.noise_V_rms,
            "realtime": bool(self.p["realtime"]),
            "acquire": True,
            "max_acquire_rate_hz": self.p["max_acquire_rate_hz"],
            "max_acquire_samples": self.p["max_acquire_samples"],
        }

    def on_command(self, msg: SignalBlock) -> None:
        if msg.run_id == self.broken_run:
            return
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if stamp_ns < self.started_ns:
            # History replayed to a plant that (re)started late: never play old commands.
            if msg.run_id != self.stale_run:
                self.stale_run = msg.run_id
                self.get_logger().warning(
                    f"ignoring run {msg.run_id}: commanded before this node started"
                )
            return
        rate = self.config.sample_rate_Hz
        if abs(msg.sample_rate_hz - rate) > 1e-9 * rate:
            # Simulating at another rate would stretch time: every tau off by the ratio.
            self.refuse(
                msg.run_id,
                f"run {msg.run_id} is commanded at {msg.sample_rate_hz:g} Hz but sim_plant "
                f"runs at {rate:g} Hz; set the same sample_rate_hz for z_piezo_driver and "
                "sim_plant",
            )
            return
        if msg.block_index == 0:
            self.plant.reset()
            self.run_id, self.next_index, self.in_run = msg.run_id, 0, True
            self.t0 = time.monotonic()
            self.get_logger().info(f"run {msg.run_id}: playing")
        if msg.run_id != self.run_id or msg.first_sample_index != self.next_index:
            self.end_run(
                f"command gap: expected {self.run_id} sample {self.next_index}, got "
                f"{msg.run_id} sample {msg.first_sample_index}"
            )
            return
        u = block_data(msg)
        volts = self.plant.process(u)
        self.next_index += u.size
        self.last_command_t = time.monotonic()
        self.last_u = float(u[-1]) if u.size else self.last_u
        if self.p["realtime"]:
            due = self.t0 + self.next_index / msg.sample_rate_hz
            time.sleep(max(0.0, due - time.monotonic()))
        self.pub.publish(
            derived_block(
                msg,
                "photodiode",
                "V",
                volts,
                surface=self.plant.surface,
                stamp=self.get_clock().now().to_msg(),
            )
        )
        if msg.last:
            self.in_run = False

    def watchdog(self) -> None:
        if not self.in_run or time.monotonic() - self.last_command_t < self.p["watchdog_s"]:
            return
        self.end_run(
            f"command stream of run {self.run_id} stopped for > "
            f"{self.p['watchdog_s']:g} s at sample {self.next_index} (driver gone?)"
        )

    def before_shutdown(self) -> None:
        if self.in_run:
            self.end_run(f"shutting down during run {self.run_id}")

    def refuse(self, run_id: str, why: str) -> None:
        """Refuse every block of ``run_id``: end it if it is playing, tell the driver."""
        if self.in_run and run_id == self.run_id:
            self.end_run(why)
            return
        self.broken_run = run_id
        self.get_logger().error(f"{why}; nothing of this run is played")
        self.publish_fault(run_id, why)

    def end_run(self, why: str) -> None:
        """Ramp the simulated piezo to 0 V and refuse the rest of the current run."""
        self.in_run = False
        self.broken_run = self.run_id
        self.plant.process(ramp_down(self.last_u, self.config.sample_rate_Hz))
        self.get_logger().error(
            f"{why}: piezo ramped from {self.last_u:.3g} V to 0 V; the rest of this run is refused"
        )
        self.last_u = 0.0
        self.publish_fault(self.run_id, why)

    def publish_fault(self, run_id: str, why: str) -> None:
        """The driver's backend fails the run at once with this message (no ack timeout)."""
        text = json.dumps({"run_id": run_id, "node": self.get_name(), "message": why})
        self.pub_fault.publish(String(data=text))

    def on_stage(self, msg: PointStamped) -> None:
        """Follow the stage: the surface under the tip is where the stage put the holder.

        A lateral move retracts, moves and re-approaches (the plant resets); a z move only
        shifts the surface (``surface_position_m`` - stage z): time and creep go on.  Either
        during a run ends the run.
        """
        x, y, z = float(msg.point.x), float(msg.point.y), float(msg.point.z)
        surface = "hard" if x >= self.p["hard_reference_x_m"] else "soft"
        lateral = (x, y) != self.stage_xy
        # The same position again during a run (a restarted stage's latch): nothing moved.
        if lateral or z != self.stage_z_m:
            if self.in_run:
                self.end_run(
                    f"the stage moved to x={x:g}, y={y:g}, z={z:g} m during run {self.run_id}: "
                    "the tip was dragged across (or pushed into) the sample; move the stage "
                    "between runs"
                )
            if lateral:
                self.stage_xy = (x, y)
                where = self.follow_material(x, y) if surface == "soft" else ""
                self.plant.select_surface(surface)  # retract, move, re-approach
                self.get_logger().info(
                    f"stage at x={x:g}, y={y:g} m: tip on the {surface} surface{where}"
                )
            if z != self.stage_z_m:  # approach steps come by the hundred: debug level
                self.get_logger().debug(
                    f"stage z from {self.stage_z_m:g} to {z:g} m: surface at "
                    f"{self.p['surface_position_m'] - z:g} m of piezo travel"
                )
            self.stage_z_m = z
            self.plant.surface_position_m = self.p["surface_position_m"] - z
        surface = self.plant.surface
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        state = {
            "surface": surface,
            "material": self.material,
            "x_m": x,
            "y_m": y,
            "z_m": z,
            "position_stamp_ns": stamp_ns,
        }
        self.pub_surface.publish(String(data=json.dumps(state)))

    def follow_material(self, x: float, y: float) -> str:
        """With a sample map: rebuild the plant with the material at (x, y) (same noise
        generator, surface position and surface); the log text naming it, or ''."""
        if self.sample_map is None:
            return ""
        material = self.sample_map.material_at(x, y)
        if material.name != self.material:
            self.material = material.name
            position_m = self.plant.surface_position_m
            self.config = replace(self.config, prony=material.prony)
            self.plant = PlantSimulator(self.config, self.plant.surface, rng=self.plant.rng)
            self.plant.surface_position_m = position_m
        return f" ({material.name}: 1/J(0) = {material.instantaneous_modulus_Pa:.4g} Pa)"

    # -- /nbvs/rig/acquire ------------------------------------------------------------------
    def acquire_problem(self, req) -> str | None:
        """Why ``req`` is refused (one line), or None."""
        if self.in_run:
            return f"run {self.run_id} is playing; acquire the photodiode between runs"
        max_n = self.p["max_acquire_samples"]
        why = acquire_request_problem(req, self.p["max_acquire_rate_hz"], max_n)
        if why is not None:
            return why
        rate, n = float(req.sample_rate_hz), int(req.n_samples)
        plant_n = math.ceil(n / rate * self.config.sample_rate_Hz)
        if plant_n > max_n:
            return (
                f"{n} samples at {rate:g} Hz last {n / rate:g} s: the plant would simulate "
                f"{plant_n} samples, more than max_acquire_samples = {max_n}; take fewer "
                "samples or a higher rate"
            )
        return None

    @guarded_service("acquire")
    def on_acquire(self, req, resp):
        """The photodiode alone, the drive held at its last value (0 V between runs)."""
        try:
            return self._acquire(req, resp)
        except Exception as exc:  # noqa: BLE001 - answer, never die
            resp.success, resp.message = False, f"acquire failed: {type(exc).__name__}: {exc}"
            self.get_logger().error(resp.message)
            return resp

    def _acquire(self, req, resp):
        why = self.acquire_problem(req)
        if why is not None:
            resp.success, resp.message = False, why
            self.get_logger().warning(f"acquire refused: {why}")
            return resp
        rate, n = float(req.sample_rate_hz), int(req.n_samples)
        fs = self.config.sample_rate_Hz
        plant_n = max(1, math.ceil(n / rate * fs))
        deflection = np.empty(plant_n)
        z_p = end_force = 0.0
        free = True
        # The plant is strictly proper (output k = the state before input k acts): one held
        # sample first, so that sample 0 of the record shows the state after the last stage
        # move, not before it (seen: a thermal record opening with 5 samples of the previous
        # contact deflection).
        self.plant.process(np.full(1, self.last_u))
        chunk = 1 << 16
        for start in range(0, plant_n, chunk):
            m = min(chunk, plant_n - start)
            blk = self.plant.process(np.full(m, self.last_u), return_internals=True)
            deflection[start : start + m] = blk.deflection_m
            free = free and not bool(np.any(blk.force_N > 0))
            z_p = float(blk.z_piezo_m[-1])
            end_force = float(blk.force_N[-1])
        # Sample and hold: requested sample i shows the plant's state at floor(t_i fs).
        idx = np.minimum((np.arange(n) * (fs / rate)).astype(np.int64), plant_n - 1)
        d = deflection[idx]
        c_t = self.config.calibration.sensitivity_m_per_V
        in_contact = end_force > 0
        how = "in contact" if in_contact else "free"
        if free:
            gap = self.plant.surface_position_m - z_p  # base-level tip-sample gap (m)
            h = self.p["hamaker_constant_j"]
            vdw = 0.0
            snapped = False
            if h > 0:
                pulled = van_der_waals_deflection_m(
                    gap, h, self.config.tip.radius_m, self.lever.spring_constant_N_per_m
                )
                if pulled is None:
                    snapped, vdw = True, -max(gap, 0.0)
                else:
                    vdw = pulled
            if snapped:
                # Snapped in: the lever is pulled down until the tip touches the surface.
                in_contact, how = True, f"snapped in (gap {gap:.4g} m)"
                if not self.snapped_logged:
                    self.snapped_logged = True
                    self.get_logger().warning(
                        f"the tip snapped in to the surface from a gap of {gap:.4g} m "
                        f"(Hamaker {h:g} J): treated as contact at the surface"
                    )
                d = d + vdw
            else:
                self.snapped_logged = False
                d = d + vdw
        volts = d / c_t
        if free and not in_contact:
            volts = volts + thermal_photodiode_record(self.lever, c_t, rate, n, self.plant.rng)
        noise = self.config.noise_V_rms * math.sqrt(rate / fs)
        if noise > 0:
            volts = volts + noise * self.plant.rng.standard_normal(n)
        resp.record = make_block(
            req.run_id, "photodiode", "V", volts, first_sample_index=0, sample_rate_hz=rate,
            block_index=0, last=True, record_start_index=0, record_length=n,
            surface=self.plant.surface, stamp=self.get_clock().now().to_msg(),
        )  # fmt: skip
        resp.in_contact = bool(in_contact)
        resp.success = True
        resp.message = (
            f"acquired {n} samples at {rate:g} Hz ({n / rate:g} s, drive held at "
            f"{self.last_u:.3g} V): tip {how}"
        )
        # the short readings of an approach or a ramp come by the hundred: debug level
        log = self.get_logger()
        (log.info if n >= LOGGED_ACQUIRE_SAMPLES else log.debug)(f"{req.run_id}: {resp.message}")
        return resp


def main() -> int:
    return run_node(SimPlant, num_threads=1)


if __name__ == "__main__":
    raise SystemExit(main())
