"""sim_plant: the simulated rig (piezo hysteresis, z dynamics, cantilever, contact, photodiode).

The rig side of the command stream (:mod:`nbvs_ros.nodes.rig_side`: stream checks, faults on
``/nbvs/rig/fault``, the watchdog, ``/nbvs/rig/acquire``, ``/nbvs/rig/info``) with
:class:`nbvs_ros.core.physics.plant.PlantSimulator` behind it: each command block (V) is
played through the plant and answered by the photodiode block (V), sample for sample.
Block 0 of a run starts from rest (retract and re-approach).  Runs as fast as blocks
arrive, or paced at real time (``realtime: true``); the watchdog and a refusal ramp the
simulated piezo to 0 V.

The plant follows the sample stage: it subscribes the latched ``/nbvs/stage/position``
(published by ``xy_stage``) and knows which surface is under the tip only from where the
stage is (:func:`~nbvs_ros.core.physics.at_rest.surface_at`: the hard reference from stage
x >= ``hard_reference_x_m``, the soft sample below; the position's label is never read).
A lateral move retracts and re-approaches; a z move (``point.z``, sample height) shifts the
surface - the piezo travel at first contact is ``surface_position_m`` - z - and keeps the
contact history; either during a run ends the run with a fault.  After each move the plant
answers on its private latched ``/nbvs/sim_plant/surface`` (JSON: surface, material, x_m,
y_m, z_m, position_stamp_ns), which xy_stage's ``sim`` backend waits for;
``initial_surface`` holds until a stage position arrives.

The soft sample's contact is the Lee-Radok law of the simulated indenter (``indenter``,
``tip_radius_m`` / ``half_angle_deg`` / ``punch_radius_m``, ``poisson_ratio``), its material
the ``prony_*`` series - or, with ``sample_map_file`` (:mod:`nbvs_ros.io.sample_map`), the
material at the stage's (x, y): a lateral move on the soft side rebuilds the plant with it
(same noise generator and surface position).  The rig: ``z_dc_gain_m_per_v``, the per-mode
lists ``z_mode_frequency_hz`` / ``z_mode_damping_ratio`` / ``z_mode_weight``, the
Prandtl-Ishlinskii lists ``hysteresis_thresholds_v`` / ``hysteresis_weights`` and the hard
reference's ``hard_reference_stiffness_n_per_m`` (0 = rigid); lists of unequal length or
values out of range are refused at start-up in one line (``nbvs_ros.io.rig_file`` writes
them all from one rig description).

``/nbvs/rig/acquire`` records the photodiode alone between runs:
:func:`~nbvs_ros.core.physics.at_rest.record_at_rest` with the drive held at its last value
(the lever ``cantilever_resonance_hz``, ``cantilever_quality_factor``, ``temperature_k``;
the van der Waals pull ``hamaker_constant_j``, a snapped-in tip counting as in contact),
also bounded by the plant samples it simulates (``max_acquire_samples``).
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
from numpy.typing import NDArray
from std_msgs.msg import String

from ..core.model.indenter import Indenter
from ..core.model.prony import PronySeries
from ..core.model.rig import (
    HARD_REFERENCE_FROM_X_M,
    TABLE_II_AVERAGE,
    Calibration,
)
from ..core.model.waveform import ramp_down
from ..core.physics.at_rest import HOME_SURFACE, AtRest, plant_samples, record_at_rest, surface_at
from ..core.physics.hysteresis import HysteresisParams
from ..core.physics.plant import SURFACES, PlantConfig, PlantSimulator
from ..core.physics.zdynamics import ZDynamics, ZMode
from ..graph import LATCHED_QOS, Topics
from ..io.sample_map import SampleMap, SampleMapError, load_sample_map
from ..stream import block_data
from .defaults import SimPlantDefaults
from .params import Param, ParameterError, core_kwargs, field_param, indenter_params
from .rig_side import RIG_PARAMS, Recorded, RigNode
from .runner import run_node

_NODE = SimPlantDefaults()
_D = PlantConfig()
_REST = AtRest()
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
        _NODE.hard_reference_stiffness_n_per_m,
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
        _NODE.sample_map_file,
        "heterogeneous sample: YAML file of materials by stage position (config/samples/); "
        "empty = a uniform sample of the prony_* parameters",
    ),
    Param(
        "initial_surface",
        HOME_SURFACE,
        "surface under the tip until the stage's position arrives",
        choices=SURFACES,
    ),
    field_param(
        _REST,
        "cantilever_resonance_Hz",
        "first flexural resonance f0 of the simulated lever (thermal motion of an acquire)",
        "Hz",
        1.0,
        1e8,
    ),
    field_param(
        _REST,
        "cantilever_quality_factor",
        "quality factor Q of the lever's first mode (in the medium)",
        "",
        0.01,
        1e6,
    ),
    field_param(
        _REST, "temperature_K", "temperature of the lever (thermal motion)", "K", 1e-3, 1e4
    ),
    field_param(
        _REST,
        "hamaker_constant_J",
        "Hamaker constant of tip and surface: static vdW pull of a free tip; 0 = none",
        "J",
        0.0,
        1e-17,
    ),
    *RIG_PARAMS,
    Param(
        "realtime", _NODE.realtime, "pace output at the sample rate instead of as fast as possible"
    ),
)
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


class SimPlant(RigNode):
    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("sim_plant", PARAMS, **node_kwargs)
        try:
            self.config = plant_config(self.p)
            self.at_rest = AtRest(**core_kwargs(AtRest, PARAMS, self.p))
            self.sample_map: SampleMap | None = (
                load_sample_map(self.p["sample_map_file"]) if self.p["sample_map_file"] else None
            )
        except SampleMapError as exc:
            raise ParameterError(f"sim_plant.sample_map_file: {exc}") from None
        except ValueError as exc:
            raise ParameterError(f"sim_plant parameters are inconsistent: {exc}") from None
        self.material = ""  # name of the sample map's material under the tip
        self.plant = PlantSimulator(self.config, self.p["initial_surface"])
        # Compile (or load) the numba kernels now, before the node is on the graph: done in
        # the first block's callback it took seconds under load, longer than the driver's
        # ack_timeout_s, and that run failed "not acknowledged" (as SignalChain.warm_up).
        PlantSimulator(replace(self.config, noise_V_rms=0.0)).process(np.zeros(16))
        self.in_run = False
        self.last_u = 0.0  # the drive the simulated piezo holds (V)
        self.t0 = 0.0
        self.stage_xy: tuple[float, float] | None = None
        self.stage_z_m = 0.0  # sample height: the surface sits stage_z_m closer to the tip
        self.snapped_logged = False
        self.pub_surface = self.create_publisher(
            String, Topics.SIM_PLANT_SURFACE, LATCHED_QOS.profile()
        )
        self.create_subscription(
            PointStamped, Topics.STAGE_POSITION, self.on_stage, LATCHED_QOS.profile()
        )
        # Which rig this is, latched like daq_rig's, so every session and bag names its rig.
        self.serve(
            {
                "backend": "sim",
                "transport": "dds",
                "latency_samples": 0,
                "sample_rate_hz": self.config.sample_rate_Hz,
                "oversampling": self.config.oversampling,
                "noise_v_rms": self.config.noise_V_rms,
                "realtime": bool(self.p["realtime"]),
            }
        )
        k_h = self.config.hard_reference_stiffness_N_per_m
        self.get_logger().info(
            f"ready on surface {self.plant.surface!r}, M = {self.config.oversampling}, "
            f"noise {self.config.noise_V_rms * 1e3:g} mV rms, realtime={self.p['realtime']}; "
            f"z {self.config.z_dynamics.dc_gain_m_per_V * 1e9:g} nm/V with "
            f"{len(self.config.z_dynamics.modes)} modes, K_t "
            f"{self.config.calibration.spring_constant_N_per_m:g} N/m, hard reference "
            + ("rigid" if math.isinf(k_h) else f"{k_h:g} N/m")
        )

    # -- the rig side's hooks ---------------------------------------------------------------
    @property
    def sample_rate_Hz(self) -> float:
        return self.config.sample_rate_Hz

    @property
    def playing(self) -> bool:
        return self.in_run

    def rig_surface(self) -> str:
        return self.plant.surface

    def play(self, msg: SignalBlock) -> list[tuple[SignalBlock, NDArray[np.float64]]]:
        if msg.block_index == 0:
            self.plant.reset()
            self.in_run, self.t0 = True, time.monotonic()
        u = block_data(msg)
        volts = self.plant.process(u)
        self.last_u = float(u[-1]) if u.size else self.last_u
        if self.p["realtime"]:
            due = self.t0 + (self.next_index + u.size) / msg.sample_rate_hz
            time.sleep(max(0.0, due - time.monotonic()))
        if msg.last:
            self.in_run = False
        return [(msg, volts)]

    def stop_run(self) -> str:
        """Ramp the simulated piezo to 0 V."""
        self.in_run = False
        self.plant.process(ramp_down(self.last_u, self.config.sample_rate_Hz))
        done = f"piezo ramped from {self.last_u:.3g} V to 0 V"
        self.last_u = 0.0
        return done

    def extra_acquire_problem(self, req: Any) -> str | None:
        rate, n, max_n = (
            float(req.sample_rate_hz),
            int(req.n_samples),
            self.p["max_acquire_samples"],
        )
        plant_n = plant_samples(n, rate, self.config.sample_rate_Hz)
        if plant_n > max_n:
            return (
                f"{n} samples at {rate:g} Hz last {n / rate:g} s: the plant would simulate "
                f"{plant_n} samples, more than max_acquire_samples = {max_n}; take fewer "
                "samples or a higher rate"
            )
        return None

    def record(self, req: Any) -> Recorded:
        """The photodiode alone, the drive held at its last value (0 V between runs)."""
        rec = record_at_rest(
            self.plant, self.last_u, float(req.sample_rate_hz), int(req.n_samples), self.at_rest
        )
        if rec.snapped_in and not self.snapped_logged:
            self.get_logger().warning(
                f"the tip snapped in to the surface from a gap of {rec.gap_m:.4g} m (Hamaker "
                f"{self.at_rest.hamaker_constant_J:g} J): treated as contact at the surface"
            )
        self.snapped_logged = rec.snapped_in
        note = f"drive held at {self.last_u:.3g} V, tip {rec.describe()}"
        return Recorded(rec.photodiode_V, rec.in_contact, note)

    # -- the stage --------------------------------------------------------------------------
    def on_stage(self, msg: PointStamped) -> None:
        """Follow the stage: the surface under the tip is where the stage put the holder.

        A lateral move retracts, moves and re-approaches (the plant resets); a z move only
        shifts the surface (``surface_position_m`` - stage z): time and creep go on.  Either
        during a run ends the run.
        """
        x, y, z = float(msg.point.x), float(msg.point.y), float(msg.point.z)
        surface = surface_at(x, self.p["hard_reference_x_m"])
        lateral = (x, y) != self.stage_xy
        # The same position again during a run (a restarted stage's latch): nothing moved.
        if lateral or z != self.stage_z_m:
            if self.in_run:
                self.fail(
                    self.run_id,
                    f"the stage moved to x={x:g}, y={y:g}, z={z:g} m during run {self.run_id}: "
                    "the tip was dragged across (or pushed into) the sample; move the stage "
                    "between runs",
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


def main() -> int:
    return run_node(SimPlant, num_threads=1)


if __name__ == "__main__":
    raise SystemExit(main())
